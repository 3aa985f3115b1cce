//! The cosine estimator, on lavapipe under validation: the GPU against a CPU model of the same
//! estimator on the GPU's own voxels, against ray-traced AO, on open planes and beside a wall.

mod common;

use common::{camera_of, open_quad, pixel_rays, scene, validated};
use glam::{DVec3, Vec3};
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::reference::ao::{silhouette_mask, Tracer};
use slicemap_ao::tooling::reference::cosine;
use slicemap_ao::tooling::report::scores;
use slicemap_ao::tooling::scene::{cuboid, Scene};
use slicemap_ao::tooling::{Settings, SlicemapAo};
use slicemap_ao::AoScale;
use slicemap_ao::{Estimator, Motion};

const COSINE: Estimator = Estimator::cosine();

fn renderer(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    size: u32,
    voxels_per_radius: f64,
    options: HostOptions,
) -> SlicemapAo {
    let settings = Settings {
        radius: scene.defaults.radius,
        voxels_per_radius,
        width: size,
        height: size,
    };
    SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, options).expect("renderer")
}

/// Boxes on a floor, every face axis-aligned (so that the G-buffer's normals are exact and the
/// model sees the very normal the GPU does): a staircase, a pillar and a low lintel.
fn stairs() -> Scene {
    let mut objects = vec![cuboid(
        "floor",
        DVec3::new(-3.0, -0.3, -3.0),
        DVec3::new(3.0, 0.0, 3.0),
    )];
    for k in 0..4 {
        let x = -1.5 + 0.45 * k as f64;
        objects.push(cuboid(
            &format!("step {k}"),
            DVec3::new(x, 0.0, -1.0),
            DVec3::new(1.0, 0.25 * (k + 1) as f64, 1.0),
        ));
    }
    objects.push(cuboid(
        "pillar",
        DVec3::new(1.3, 0.0, 1.2),
        DVec3::new(1.6, 1.8, 1.5),
    ));
    objects.push(cuboid(
        "lintel",
        DVec3::new(-1.0, 0.6, 1.4),
        DVec3::new(1.6, 0.75, 1.9),
    ));
    let mut s = scene(objects, 0.4);
    s.defaults.eye = DVec3::new(3.2, 2.8, 3.6);
    s.defaults.target = DVec3::new(0.0, 0.4, 0.0);
    s
}

/// The resolve (`glsl/upsample.comp`) on the CPU: pixel i's AO from the 5x5 samples around
/// it, weights 1 2 2 + t 2 1 along each axis times the plane, normal and distance weights
/// (`reach`: R in voxels), t one less the outer ring's mean distance weight (a sample past the
/// image or without a plane: 0);
/// `samples[j]`: (AO, point, normal) of pixel j, `None` where it has none.
fn resolve(samples: &[Option<(f32, Vec3, Vec3)>], size: u32, i: usize, reach: f32) -> f32 {
    let Some((_, p, n)) = samples[i] else {
        return 1.0;
    };
    let (x, y) = ((i as u32 % size) as i64, (i as u32 / size) as i64);
    let (mut nearest, mut nearest_ao) = (1e30f32, 1.0);
    // (dx, dy, weight before the axis weights, AO) of each of the 5x5 samples that has one.
    let mut taken = Vec::new();
    let mut ring = 0.0f32;
    for dy in -2..=2i64 {
        for dx in -2..=2i64 {
            let (sx, sy) = (x + dx, y + dy);
            if sx < 0 || sy < 0 || sx >= size as i64 || sy >= size as i64 {
                continue;
            }
            let Some((a, pj, nj)) = samples[(sy * size as i64 + sx) as usize] else {
                continue;
            };
            let off_plane = (nj.dot(p) - nj.dot(pj)).abs();
            let outer = dx.abs() == 2 || dy.abs() == 2;
            let near = (1.0 - (pj - p).length() / reach).clamp(0.0, 1.0);
            if outer {
                ring += near;
            }
            let w = (1.0 - off_plane).clamp(0.0, 1.0) * nj.dot(n).max(0.0) * near;
            taken.push((dx, dy, w, a));
            if off_plane < nearest {
                (nearest, nearest_ao) = (off_plane, a);
            }
        }
    }
    let t = 1.0 - ring / 16.0;
    let axis = |d: i64| match d.abs() {
        2 => 1.0,
        1 => 2.0,
        _ => 2.0 + t,
    };
    let (mut weight, mut occlusion) = (0.0f32, 0.0f32);
    for (dx, dy, w, a) in taken {
        let w = axis(dx) * axis(dy) * w;
        weight += w;
        occlusion += w * (1.0 - a);
    }
    if weight > 1e-3 {
        1.0 - occlusion / weight
    } else {
        nearest_ao
    }
}

/// Mean |GPU - CPU model| over the shaded pixels of `scene` at K = `k`, of the AO before the
/// resolve and of the image, and how many pixels. The model reads the GPU's slicemap and each
/// pixel's point and AO before the resolve as the GPU computed them (the load-counting frame's
/// records), with the normal of the face the pixel sees.
fn model_gap(scene: &Scene, k: f64) -> (f64, f64, usize) {
    validated(|ctx| {
        let size = 64;
        let options = HostOptions {
            estimator: COSINE,
            count_loads: true,
            ..HostOptions::default()
        };
        let mut r = renderer(ctx, scene, size, k, options);
        let camera = camera_of(scene);
        let (ao, _) = r.render(&camera).expect("render");
        let (_, records) = r.count_loads(&camera).expect("count loads");
        let bits = r.voxelize_and_read().expect("read back");
        let grid = r.grid;
        let surface = Tracer::new(scene).surface_points(&camera, size, size, &scene.bounds());
        let Estimator::Cosine { directions } = COSINE else {
            unreachable!()
        };
        let mut samples = vec![None; records.len()];
        let (mut gap, mut pixels) = (0.0, 0);
        for (i, (record, point)) in records.iter().zip(&surface).enumerate() {
            let Some(point) = point else { continue };
            if record[3] == 0.0 {
                continue;
            }
            let n = grid.permute(point.normal).as_vec3();
            assert!(
                n.abs().max_element() > 0.999_999,
                "pixel {i}: the scene's faces are axis-aligned, normal {n}"
            );
            let p = Vec3::new(record[0], record[1], record[2]);
            let phase = ((i as u32 % size) & 3) + 4 * ((i as u32 / size) & 3);
            let (model, _) =
                cosine::cosine_ao(&bits, grid.slices(), p, n, k as f32, directions, phase, 16);
            // The record holds 1 + the AO before the resolve.
            let raw = record[3] - 1.0;
            gap += (raw - model).abs() as f64;
            samples[i] = Some((raw, p, n));
            pixels += 1;
        }
        let resolved_gap: f64 = (0..records.len())
            .filter(|&i| samples[i].is_some())
            .map(|i| (ao[i] - resolve(&samples, size, i, k as f32)).abs() as f64)
            .sum();
        let pixels_f = pixels.max(1) as f64;
        (gap / pixels_f, resolved_gap / pixels_f, pixels)
    })
}

#[test]
fn the_gpu_matches_the_cpu_model_on_its_own_voxels() {
    let scenes = [
        ("room", Scene::builtin("room").unwrap()),
        ("thin-walls", Scene::builtin("thin-walls").unwrap()),
        ("stairs", stairs()),
    ];
    for (name, s) in &scenes {
        for k in [2.0, 4.0] {
            let (gap, resolved, pixels) = model_gap(s, k);
            eprintln!(
                "{name}, K = {k}: mean |GPU - model| {gap:.2e} before the resolve, {resolved:.2e} after, over {pixels} pixels"
            );
            assert!(pixels > 1500, "{name}: only {pixels} shaded pixels");
            assert!(gap <= 1e-3, "{name}, K = {k}: mean gap {gap}");
            assert!(
                resolved <= 1e-3,
                "{name}, K = {k}: mean gap {resolved} after the resolve"
            );
        }
    }
}

/// The mean absolute error against ray-traced AO (the reference's default rays) of `estimator`
/// on `scene` at 128 x 128 and K = 4.
fn ray_traced_mae(scene: &Scene, estimator: Estimator) -> f64 {
    let size = 128;
    let ao = validated(|ctx| {
        let options = HostOptions {
            estimator,
            ..HostOptions::default()
        };
        let mut r = renderer(ctx, scene, size, 4.0, options);
        r.render(&camera_of(scene)).expect("render").0
    });
    let s = scores(
        scene,
        &camera_of(scene),
        size,
        size,
        scene.defaults.radius,
        &ao,
    )
    .expect("scores");
    s.ray_traced.stats.expect("scored pixels").mae
}

/// Against ray-traced AO at 128 x 128, K = 4 (measured: default 0.0109 cosine, 0.0639 sphere;
/// room 0.0062 and 0.0508): the cosine estimator within its measured error and under half the
/// sphere's. (A march started a voxel's whole extent above the surface, every filled voxel
/// blocking, read 0.0157 on default.)
#[test]
fn ray_traced_error_on_two_built_in_scenes() {
    for (name, bound) in [("default", 0.012), ("room", 0.007)] {
        let s = Scene::builtin(name).unwrap();
        let (cosine, sphere) = (
            ray_traced_mae(&s, COSINE),
            ray_traced_mae(&s, Estimator::Sphere),
        );
        eprintln!("{name}: MAE against ray-traced AO, cosine {cosine:.4}, sphere {sphere:.4}");
        assert!(cosine <= bound, "{name}: cosine MAE {cosine} over {bound}");
        assert!(
            cosine <= 0.5 * sphere,
            "{name}: cosine {cosine} against sphere {sphere}"
        );
    }
}

/// An open square of side 6 through the origin with unit normal `n`, seen from along it.
fn open_plane(n: DVec3) -> Scene {
    let helper = if n.y.abs() < 0.9 { DVec3::Y } else { DVec3::X };
    let t = helper.cross(n).normalize() * 3.0;
    let b = n.cross(t);
    let quad = open_quad("plane", [-t - b, t - b, t + b, -t + b]);
    let mut s = scene(vec![quad], 0.4);
    s.defaults.eye = 2.5 * n + 0.7 * t.normalize() + 0.4 * b.normalize();
    s.defaults.target = DVec3::ZERO;
    s.defaults.up = b.normalize();
    s
}

#[test]
fn open_planes_read_exactly_one_at_every_orientation_and_half_resolution() {
    let normals = [
        DVec3::Y,
        DVec3::new(0.3, 1.0, 0.1),
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(-0.8, 0.45, 0.2),
        DVec3::new(0.05, 0.2, -1.0),
    ];
    for n in normals {
        let s = open_plane(n.normalize());
        for ao_scale in [AoScale::Full, AoScale::Half] {
            let ao = validated(|ctx| {
                let options = HostOptions {
                    estimator: COSINE,
                    ao_scale,
                    ..HostOptions::default()
                };
                let mut r = renderer(ctx, &s, 64, 4.0, options);
                r.render(&camera_of(&s)).expect("render").0
            });
            let worst = ao.iter().cloned().fold(1.0f32, f32::min);
            assert_eq!(worst, 1.0, "plane with normal {n}, AO scale {ao_scale:?}");
        }
    }
}

/// Ray-traced AO on a floor at distance `d` from an infinite wall at least 2R tall: the
/// cosine-weighted directions project uniformly onto the unit disk, and those that reach the
/// wall within 2R are the disk's segment beyond a = d / 2R.
fn wall_ray_traced_ao(d: f64, r: f64) -> f64 {
    let a = (d / (2.0 * r)).clamp(0.0, 1.0);
    1.0 - (a.acos() - a * (1.0 - a * a).sqrt()) / std::f64::consts::PI
}

/// The error of the cosine estimator with `directions` against [`wall_ray_traced_ao`] on the
/// floor of `builtin:wall` beside a wall 2.5 tall (K = 4), d from 0 to 2R: (pixels, the range
/// of d covered, max, mean).
fn wall_profile(directions: u32) -> (usize, (f64, f64), f64, f64) {
    let base = Scene::builtin("wall").unwrap();
    let wall_x = 0.031;
    let floor = base.objects[0].clone();
    let wall = cuboid(
        "wall",
        DVec3::new(wall_x, 0.0, -4.0),
        DVec3::new(wall_x + 1.0, 2.5, 4.0),
    );
    let mut s = Scene::new(vec![floor, wall]).unwrap();
    s.defaults = base.defaults;
    s.defaults.eye.x = wall_x - 1.0;
    s.defaults.target.x = wall_x - 1.0;
    let r = s.defaults.radius;
    let (ao, rays) = validated(|ctx| {
        let options = HostOptions {
            estimator: Estimator::Cosine { directions },
            ..HostOptions::default()
        };
        let mut renderer = renderer(ctx, &s, 128, 4.0, options);
        let camera = camera_of(&s);
        let ao = renderer.render(&camera).expect("render").0;
        (ao, pixel_rays(&renderer, &camera))
    });
    let (mut pixels, mut max, mut sum, mut covered) = (0, 0.0f64, 0.0, (f64::MAX, f64::MIN));
    for (a, (o, dir)) in ao.iter().zip(&rays) {
        if dir.y >= 0.0 {
            continue;
        }
        let hit = *o + *dir * (-o.y / dir.y);
        let d = wall_x - hit.x;
        if !(0.0..=2.0 * r).contains(&d) || hit.z.abs() > 2.0 || hit.x < -4.0 + 2.0 * r {
            continue;
        }
        let e = (*a as f64 - wall_ray_traced_ao(d, r)).abs();
        pixels += 1;
        max = max.max(e);
        sum += e;
        covered = (covered.0.min(d), covered.1.max(d));
    }
    let mean = sum / pixels.max(1) as f64;
    eprintln!(
        "wall profile, {directions} directions: {pixels} pixels, d in [{:.3}, {:.3}]: max {max:.4}, mean {mean:.4}",
        covered.0, covered.1
    );
    assert!(pixels > 500, "too few floor pixels near the wall: {pixels}");
    assert!(
        covered.0 < 0.1 * r && covered.1 > 1.8 * r,
        "profile not covered: {covered:?}"
    );
    (pixels, covered, max, mean)
}

/// AO against the distance to a wall follows the analytic ray-traced profile. Bounds: the grid
/// knows the wall's face to half a voxel (R / 8) and the profile's slope is at most 1 / (pi R),
/// which bounds that part by 0.04; the fixed directions count the disk's segment in steps (the
/// resolve averages a 4x4 block's sixteen subsets, 16 N directions, over a 5x5 footprint), which
/// for 128 directions' projections onto this wall's normal leaves little. Measured: 8
/// directions a pixel max 0.045, mean 0.015 (four subsets over a 3x3 footprint: 0.095 and
/// 0.023); 64 directions max 0.041, mean 0.015.
#[test]
fn wall_profile_follows_the_ray_traced_value() {
    for (directions, max_bound, mean_bound) in [(8, 0.06, 0.02), (64, 0.05, 0.02)] {
        let (_, _, max, mean) = wall_profile(directions);
        assert!(max <= max_bound, "{directions} directions: max error {max}");
        assert!(
            mean <= mean_bound,
            "{directions} directions: mean error {mean}"
        );
    }
}

/// The cosine bent normal against the ray-traced one (the unit mean of the reference's
/// unblocked rays) over the occluded pixels off silhouettes of `builtin:default`, 96 x 96,
/// K = 4: the mean angle in degrees, measured 8.3 (the sphere's bent normal: 9.0; 14.4 when
/// each pixel's directions were one spiral arm of the set, without the skew of
/// `slicemap_ao_cosine_index`). The bent normal is not resolved: each pixel's comes from its
/// own subset of the directions (8).
#[test]
fn bent_normals_follow_the_ray_traced_bent_normal() {
    let s = Scene::builtin("default").unwrap();
    let size = 96;
    let camera = camera_of(&s);
    let bent = |estimator| {
        validated(|ctx| {
            let options = HostOptions {
                estimator,
                bent_normal_format: Some(ash::vk::Format::R32G32B32A32_SFLOAT),
                ..HostOptions::default()
            };
            let mut r = renderer(ctx, &s, size, 4.0, options);
            r.render(&camera).expect("render");
            r.read_bent_normals().expect("bent normals")
        })
    };
    let (cosine, sphere) = (bent(COSINE), bent(Estimator::Sphere));
    let tracer = Tracer::new(&s);
    let surface = tracer.surface_points(&camera, size, size, &s.bounds());
    let silhouette = silhouette_mask(&surface, size, size, s.defaults.radius);
    let (mut angle_cosine, mut angle_sphere, mut pixels) = (0.0, 0.0, 0);
    for (i, point) in surface.iter().enumerate() {
        let Some(point) = point else { continue };
        let (ao, reference) =
            tracer.ray_traced_visibility(point, 2.0 * s.defaults.radius, 256, i as u32);
        if silhouette[i] || ao >= 0.97 {
            continue;
        }
        let angle = |b: [f32; 3]| {
            let b = Vec3::from(b).as_dvec3().normalize_or_zero();
            b.dot(reference).clamp(-1.0, 1.0).acos().to_degrees()
        };
        angle_cosine += angle(cosine[i]);
        angle_sphere += angle(sphere[i]);
        pixels += 1;
    }
    let (angle_cosine, angle_sphere) = (
        angle_cosine / pixels.max(1) as f64,
        angle_sphere / pixels.max(1) as f64,
    );
    eprintln!(
        "bent normals over {pixels} occluded pixels: cosine {angle_cosine:.2} degrees, sphere {angle_sphere:.2}"
    );
    assert!(pixels > 500, "only {pixels} occluded pixels");
    assert!(
        angle_cosine <= 9.0,
        "cosine bent normal off by {angle_cosine} degrees"
    );
    assert!(
        angle_sphere <= 9.5,
        "sphere bent normal off by {angle_sphere} degrees"
    );
}

/// A static scene gives the same image every frame (no per-frame rotation of the directions),
/// and the cosine estimator works through cascades (two forced levels against the single grid)
/// and an orthographic camera, all under validation.
#[test]
fn static_frames_repeat_and_cascades_and_ortho_work() {
    let s = Scene::builtin("default").unwrap();
    let size = 64;
    let frames = |options: HostOptions, camera: &slicemap_ao::tooling::Camera| {
        validated(|ctx| {
            let mut r = renderer(ctx, &s, size, 4.0, options);
            let a = r.render(camera).expect("render").0;
            let b = r.render(camera).expect("render").0;
            (a, b)
        })
    };
    let camera = camera_of(&s);
    let single = HostOptions {
        estimator: COSINE,
        ..HostOptions::default()
    };
    let (a, b) = frames(single, &camera);
    assert_eq!(a, b, "a static scene's frames differ");
    assert!(a.iter().any(|x| *x < 0.9), "no occlusion");
    let cascaded = HostOptions {
        cascade: slicemap_ao::CascadeDesc {
            levels: Some(2),
            ..Default::default()
        },
        ..single
    };
    let (c, _) = frames(cascaded, &camera);
    let mean = a.iter().zip(&c).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
    eprintln!("cascade of 2 against the single grid: mean |difference| {mean:.4}");
    assert!(mean < 0.01, "cascade against the single grid: {mean}");
    let ortho = slicemap_ao::tooling::Camera {
        ortho_height: Some(6.0),
        ..camera
    };
    let (o, _) = frames(single, &ortho);
    assert!(o.iter().all(|x| (0.0..=1.0).contains(x)));
    assert!(o.iter().any(|x| *x < 0.9), "ortho: no occlusion");
}
