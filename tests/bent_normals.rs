//! Bent normals and multi-bounce: the AO image unchanged when bent normals are asked for, the
//! bent normals against the exact CPU reference (and the plain normal), the octahedral format
//! against the float one, the options the module refuses, and the multi-bounce fit on the
//! GPU's output against the same fit applied to the plain AO.

mod common;

use ash::vk;
use common::validated;
use slicemap_ao::multi_bounce;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::reference::ao::{references, ReferenceOptions};
use slicemap_ao::tooling::report::{bent_normal_error, BENT_NORMAL_AO_BELOW};
use slicemap_ao::tooling::{Camera, Scene, Settings, SlicemapAo};
use slicemap_ao::AoScale;
use slicemap_ao::Motion;
use slicemap_ao::SlicemapLayout;

const SIZE: u32 = 64;

fn settings(scene: &Scene, k: f64) -> Settings {
    Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: k,
        width: SIZE,
        height: SIZE,
    }
}

fn bent_options(format: vk::Format) -> HostOptions {
    HostOptions {
        bent_normal_format: Some(format),
        ..HostOptions::default()
    }
}

/// One frame's AO and, when asked, bent normals.
fn render(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    camera: &Camera,
    settings: Settings,
    options: HostOptions,
) -> (Vec<f32>, Option<Vec<[f32; 3]>>) {
    let mut r = SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, options)
        .expect("renderer");
    let (ao, _) = r.render(camera).expect("frame");
    let bent = options
        .bent_normal_format
        .map(|_| r.read_bent_normals().expect("bent normals"));
    (ao, bent)
}

fn angle_degrees(a: [f32; 3], b: [f32; 3]) -> f64 {
    let a = glam::Vec3::from(a).as_dvec3().normalize();
    let b = glam::Vec3::from(b).as_dvec3().normalize();
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn the_ao_image_is_bit_identical_with_and_without_bent_normals() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let cases = [
        (SlicemapLayout::default(), 4.0),
        (SlicemapLayout::from_name("bricks2x2").unwrap(), 4.0),
        (SlicemapLayout::from_name("bricks4x4").unwrap(), 4.0),
        (SlicemapLayout::default(), 8.0),
    ];
    validated(|ctx| {
        for (layout, k) in cases {
            let plain = HostOptions {
                layout,
                ..HostOptions::default()
            };
            let with = HostOptions {
                layout,
                ..bent_options(vk::Format::R16G16B16A16_SFLOAT)
            };
            let (a, _) = render(ctx, &scene, &camera, settings(&scene, k), plain);
            let (b, bent) = render(ctx, &scene, &camera, settings(&scene, k), with);
            let differing = a.iter().zip(&b).filter(|(x, y)| x != y).count();
            assert_eq!(differing, 0, "{} K = {k}", layout.name());
            // The bent normals were written: unit vectors where geometry is seen.
            let bent = bent.unwrap();
            let units = bent
                .iter()
                .filter(|v| (glam::Vec3::from(**v).length() - 1.0).abs() < 1e-2)
                .count();
            assert!(units > bent.len() / 2, "{} of {} unit", units, bent.len());
        }
    });
}

#[test]
fn bent_normals_match_the_exact_reference_and_beat_the_plain_normal() {
    // K = 4 reads one window layer (a row's words counted), K = 8 two (each column's word).
    for (name, k) in [("default", 4.0), ("room", 4.0), ("default", 8.0)] {
        let scene = Scene::builtin(name).unwrap();
        let camera = Camera::of_scene(&scene);
        let (ao, bent) = validated(|ctx| {
            let options = bent_options(vk::Format::R16G16B16A16_SFLOAT);
            render(ctx, &scene, &camera, settings(&scene, k), options)
        });
        let bent = bent.unwrap();
        let options = ReferenceOptions {
            rays: 1,
            columns_per_radius: 16.0,
            ..Default::default()
        };
        let r = scene.defaults.radius;
        let refs = references(&scene, &camera, SIZE, SIZE, r, &options).unwrap();
        let stats = bent_normal_error(&bent, &refs).expect("occluded pixels");
        let normals: Vec<[f32; 3]> = refs
            .surface
            .iter()
            .map(|s| s.map_or([0.0; 3], |s| s.normal.as_vec3().to_array()))
            .collect();
        let plain = bent_normal_error(&normals, &refs).unwrap();
        eprintln!(
            "{name}: {} pixels with exact AO < {BENT_NORMAL_AO_BELOW}: bent mean {:.2} p95 {:.2}, plain normal mean {:.2} p95 {:.2} degrees",
            stats.pixels, stats.mean, stats.p95, plain.mean, plain.p95
        );
        assert!(stats.pixels > 100, "{name}: {} pixels", stats.pixels);
        assert!(stats.mean <= 3.0, "{name}: mean {:.2} degrees", stats.mean);
        assert!(
            stats.mean < plain.mean / 2.0,
            "{name}: bent {:.2} against plain {:.2}",
            stats.mean,
            plain.mean
        );
        // Where the GPU sees nothing filled, the bent normal is the normal (up to RGBA16F and
        // the G-buffer's interpolation).
        let mut open = 0;
        for (i, s) in refs.surface.iter().enumerate() {
            if let (Some(s), 1.0, false) = (s, ao[i], refs.silhouette[i]) {
                let angle = angle_degrees(bent[i], s.normal.as_vec3().to_array());
                assert!(
                    angle < 0.5,
                    "{name}: pixel {i} {angle} degrees off its normal"
                );
                open += 1;
            }
        }
        assert!(open > 0, "{name}: no unoccluded pixel");
        // Background: zero.
        for (i, s) in refs.surface.iter().enumerate() {
            if s.is_none()
                && !refs
                    .silhouette
                    .get(i.wrapping_sub(1))
                    .copied()
                    .unwrap_or(true)
            {
                assert_eq!(bent[i], [0.0; 3], "{name}: background pixel {i}");
            }
        }
    }
}

#[test]
fn octahedral_bent_normals_decode_to_the_float_ones() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let s = settings(&scene, 4.0);
    let (float, octahedral) = validated(|ctx| {
        let a = render(
            ctx,
            &scene,
            &camera,
            s,
            bent_options(vk::Format::R32G32B32A32_SFLOAT),
        );
        let b = render(
            ctx,
            &scene,
            &camera,
            s,
            bent_options(vk::Format::R16G16_SFLOAT),
        );
        (a.1.unwrap(), b.1.unwrap())
    });
    let mut compared = 0;
    for (f, o) in float.iter().zip(&octahedral) {
        if *f != [0.0; 3] {
            let angle = angle_degrees(*f, *o);
            assert!(angle < 0.2, "{f:?} against {o:?}: {angle} degrees");
            compared += 1;
        }
    }
    assert!(compared > (SIZE * SIZE / 2) as usize);
}

#[test]
fn options_the_module_refuses_are_errors() {
    let scene = Scene::builtin("default").unwrap();
    let s = settings(&scene, 4.0);
    let bent = bent_options(vk::Format::R16G16B16A16_SFLOAT);
    let cases = [
        (
            HostOptions {
                ao_scale: AoScale::Half,
                ..bent
            },
            "full resolution",
        ),
        (
            HostOptions {
                layout: SlicemapLayout::from_name("bytes").unwrap(),
                ..bent
            },
            "bytes",
        ),
        (
            HostOptions {
                count_loads: true,
                ..bent
            },
            "load-counting",
        ),
        (
            bent_options(vk::Format::R8G8B8A8_UNORM),
            "bent-normal format",
        ),
        (
            HostOptions {
                albedo: Some(1.5),
                ..HostOptions::default()
            },
            "albedo",
        ),
        (
            HostOptions {
                albedo: Some(f32::NAN),
                ..HostOptions::default()
            },
            "albedo",
        ),
    ];
    validated(|ctx| {
        for (options, expected) in cases {
            let e = SlicemapAo::with_options(ctx, &scene, s, |_| Motion::Dynamic, options)
                .err()
                .expect("refused");
            assert!(e.to_string().contains(expected), "{e}");
        }
    });
}

#[test]
fn multi_bounce_end_points_on_the_cpu() {
    for albedo in [0.0, 0.25, 0.5, 0.75, 1.0] {
        // No occlusion stays none (up to 1e-4 above 1 at A = 1, which UNORM clamps), full
        // occlusion stays full.
        assert!(
            (multi_bounce(1.0, albedo) - 1.0).abs() < 2e-4,
            "A = {albedo}"
        );
        assert!(multi_bounce(1.0, albedo) >= 1.0);
        assert_eq!(multi_bounce(0.0, albedo), 0.0);
    }
    for i in 0..=100 {
        let x = i as f32 / 100.0;
        // A = 0: the fit never darkens and adds at most 1e-5.
        let zero = multi_bounce(x, 0.0);
        assert!(zero >= x && zero - x < 1e-5, "x = {x}: {zero}");
        // A = 1 brightens at least as much as A = 0.5, and stays within 2e-4 of 1.
        let one = multi_bounce(x, 1.0);
        assert!(
            one >= multi_bounce(x, 0.5) && one <= 1.0 + 2e-4,
            "x = {x}: {one}"
        );
    }
    assert!(multi_bounce(0.5, 1.0) > 0.85);
}

#[test]
fn multi_bounce_on_the_gpu_output_is_the_fit_of_the_plain_ao() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let s = settings(&scene, 4.0);
    validated(|ctx| {
        for ao_scale in [AoScale::Full, AoScale::Half] {
            let plain = HostOptions {
                ao_scale,
                ..HostOptions::default()
            };
            let (x, _) = render(ctx, &scene, &camera, s, plain);
            let darkest = x.iter().cloned().fold(1.0f32, f32::min);
            assert!(darkest < 0.5, "the scene has occluded pixels: {darkest}");
            for albedo in [0.0, 0.5, 1.0] {
                let options = HostOptions {
                    albedo: Some(albedo),
                    ..plain
                };
                let (y, _) = render(ctx, &scene, &camera, s, options);
                for (i, (x, y)) in x.iter().zip(&y).enumerate() {
                    // x comes back quantized to R16: the fit of the quantized value is within
                    // half a step times the fit's slope, plus the output's own rounding.
                    let slope = (multi_bounce((x + 1e-3).min(1.0), albedo)
                        - multi_bounce((x - 1e-3).max(0.0), albedo))
                        / 2e-3;
                    let tolerance = (0.5 * slope.abs() + 1.0) / 65535.0;
                    let expected = multi_bounce(*x, albedo).min(1.0);
                    assert!(
                        (y - expected).abs() <= tolerance,
                        "scale {ao_scale:?} A = {albedo} pixel {i}: {x} -> {y}, expected {expected}"
                    );
                    if *x == 1.0 {
                        assert_eq!(*y, 1.0, "unoccluded stays 1");
                    }
                    if albedo == 0.0 {
                        assert!((y - x).abs() <= 1.0 / 65535.0, "A = 0 leaves AO as it is");
                    }
                    assert!(*y >= x - 1.0 / 65535.0, "never darker");
                }
            }
        }
    });
}

/// The 4 x 2 bricks (16-bit windows: one window layer at K = 4, a row's words counted; two at
/// K = 8, each column's word), the 2 x 2 bricks (32-bit windows, a column a word) and the 4 x 4
/// bricks (8-bit windows: two or three layers, each column's word) hold the same voxels: their
/// bent normals agree up to the order of the float sums.
#[test]
fn bent_normals_agree_across_brick_layouts() {
    use slicemap_ao::SlicemapLayout;
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    for k in [4.0, 8.0] {
        let (a, others) = validated(|ctx| {
            let of = |layout| {
                let options = HostOptions {
                    layout,
                    ..bent_options(vk::Format::R32G32B32A32_SFLOAT)
                };
                render(ctx, &scene, &camera, settings(&scene, k), options)
                    .1
                    .unwrap()
            };
            (
                of(SlicemapLayout::Bricks4x2),
                [SlicemapLayout::Bricks2x2, SlicemapLayout::Bricks4x4].map(|l| (l, of(l))),
            )
        });
        for (layout, b) in others {
            let worst = a
                .iter()
                .zip(&b)
                .map(|(x, y)| angle_degrees(*x, *y))
                .filter(|d| d.is_finite())
                .fold(0.0, f64::max);
            assert!(
                worst < 0.05,
                "K = {k}: {layout:?}'s bent normals differ from 4 x 2 bricks' by {worst} degrees"
            );
        }
    }
}

/// The bent normal is continuous in the shaded point. The eye of `default` (K = 4, 64 x 64,
/// RGBA32F) moves in 48 steps of 1/2000 voxel; along a continuous path the bent normal's
/// second difference from step to step stays small, where a jump shows in full. Over the
/// pixels that see one surface all the way (no step of a degree or more), the 99.9th
/// percentile of the second differences is under 0.005 degrees (measured 0.0018: columns
/// entering the sphere, whose chords grow as a square root, make most of it). With the end
/// voxels' outside parts moved at the chord's ends (± h) instead of ± (h + 1/2), the
/// moment jumped by half a voxel^2 whenever a chord's end crossed a filled voxel's face: 0.022.
#[test]
fn the_bent_normals_are_continuous_along_a_camera_path() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let s = settings(&scene, 4.0);
    let voxel = s.radius / s.voxels_per_radius;
    let step = glam::DVec3::new(1.0, -2.0, 1.5).normalize() * voxel / 2000.0;
    let steps = 48;
    let frames: Vec<Vec<[f32; 3]>> = validated(|ctx| {
        let options = bent_options(vk::Format::R32G32B32A32_SFLOAT);
        let mut r = SlicemapAo::with_options(ctx, &scene, s, |_| Motion::Dynamic, options)
            .expect("renderer");
        (0..steps)
            .map(|i| {
                let moved = Camera {
                    eye: camera.eye + step * i as f64,
                    ..camera
                };
                r.render(&moved).expect("frame");
                r.read_bent_normals().expect("bent normals")
            })
            .collect()
    });
    let vector = |b: [f32; 3]| glam::Vec3::from(b).as_dvec3();
    let (mut second, mut checked, mut largest_first) = (Vec::new(), 0, 0.0f64);
    for px in 0..frames[0].len() {
        let path: Vec<glam::DVec3> = frames.iter().map(|f| vector(f[px])).collect();
        let first: Vec<f64> = path
            .windows(2)
            .map(|w| (w[1] - w[0]).length().to_degrees())
            .collect();
        // Background, or a ray that crosses a silhouette or crease on the way (a step of a
        // degree or more: it sees another surface).
        if path.contains(&glam::DVec3::ZERO) || first.iter().any(|&d| d > 1.0) {
            continue;
        }
        checked += 1;
        largest_first = first.iter().copied().fold(largest_first, f64::max);
        for w in path.windows(3) {
            let d = ((w[2] - w[1]) - (w[1] - w[0])).length().to_degrees();
            second.push(d);
        }
    }
    second.sort_by(f64::total_cmp);
    let p999 = second[second.len() * 999 / 1000];
    eprintln!(
        "camera path, {checked} pixels x {} steps: second differences p99 {:.2e}, p99.9 {p999:.2e}, max {:.2e} degrees; largest step {largest_first:.2e}",
        steps - 2,
        second[second.len() * 99 / 100],
        second[second.len() - 1],
    );
    assert!(checked > 2000, "{checked} pixels");
    assert!(
        p999 < 0.005,
        "p99.9 of the second differences: {p999} degrees"
    );
}
