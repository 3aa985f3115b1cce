//! Host-shader queries (`glsl/include/slicemap_ao.glsl`, run by the standalone host's compute
//! probe): at the G-buffer points of a frame the queried AO equals the AO pass's, for both
//! estimators, a single grid and cascades; the bent normals equal the pass's; and
//! `slicemap_ao_point` reads 1 in free space, 0 inside solids and what the CPU computes from
//! the read-back slicemap elsewhere.

mod common;

use ash::vk;
use common::validated;
use glam::DVec3;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::scene::cuboid;
use slicemap_ao::tooling::{Camera, QueryPoint, QueryValue, Scene, Settings, SlicemapAo};
use slicemap_ao::{CascadeDesc, Estimator, Motion};

const SIZE: u32 = 64;
const TOLERANCE: f32 = 1.0e-3;

/// Cascades of two small levels, placed from the camera alone (for a radius of 0.25, level 0
/// holds only part of the built-in scenes' views).
fn small_cascade() -> CascadeDesc {
    CascadeDesc {
        budget_bytes: 1 << 20,
        levels: Some(2),
        follow_view: false,
    }
}

fn renderer(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    radius: f64,
    options: HostOptions,
) -> SlicemapAo {
    renderer_k(ctx, scene, radius, 4.0, options)
}

fn renderer_k(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    radius: f64,
    voxels_per_radius: f64,
    options: HostOptions,
) -> SlicemapAo {
    let settings = Settings {
        radius,
        voxels_per_radius,
        width: SIZE,
        height: SIZE,
    };
    let options = HostOptions {
        output_format: vk::Format::R16_UNORM,
        ..options
    };
    SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, options).expect("renderer")
}

/// The frame's surface pixels (index, query at its point and normal).
fn surface_queries(r: &mut SlicemapAo, camera: &Camera) -> (Vec<f32>, Vec<(usize, QueryPoint)>) {
    let (ao, surfaces) = r.render_surfaces(camera).expect("frame");
    let points = surfaces
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|(p, n)| (i, QueryPoint::surface(p, n))))
        .collect();
    (ao, points)
}

fn run(r: &mut SlicemapAo, camera: &Camera, points: &[(usize, QueryPoint)]) -> Vec<QueryValue> {
    let list: Vec<QueryPoint> = points.iter().map(|p| p.1).collect();
    r.render_and_query(camera, &list).expect("queries").1
}

/// The largest |query - pass| over the surface pixels.
fn worst(
    points: &[(usize, QueryPoint)],
    values: &[QueryValue],
    pass: impl Fn(usize) -> f32,
) -> f32 {
    points
        .iter()
        .zip(values)
        .map(|((i, _), v)| (v.ao - pass(*i)).abs())
        .fold(0.0, f32::max)
}

/// How far each point lies inside level `level`'s window, in its voxels: the least distance to
/// any side (negative outside).
fn depth_in_level(r: &SlicemapAo, level: usize, points: &[(usize, QueryPoint)]) -> Vec<f64> {
    let grid = r.module().level_grids()[level];
    let voxel_from_world = grid.voxel_from_world();
    let (u, v) = grid.raster();
    let extent = DVec3::new(u as f64, v as f64, grid.slices() as f64);
    points
        .iter()
        .map(|(_, q)| {
            let p = voxel_from_world.transform_point3(q.position);
            p.min(extent - p).min_element()
        })
        .collect()
}

/// How many surface points lie outside level 0's window (read from coarser levels or the
/// blend between them).
fn outside_level0(r: &SlicemapAo, points: &[(usize, QueryPoint)]) -> usize {
    depth_in_level(r, 0, points)
        .into_iter()
        .filter(|d| *d < 4.0)
        .count()
}

#[test]
fn the_sphere_query_equals_the_ao_pass_at_the_gbuffer_points() {
    for name in ["default", "room"] {
        let scene = Scene::builtin(name).unwrap();
        let camera = Camera::of_scene(&scene);
        let cases = [
            (
                "single grid",
                scene.defaults.radius,
                CascadeDesc::default(),
                None,
            ),
            (
                "multi-bounce",
                scene.defaults.radius,
                CascadeDesc::default(),
                Some(0.6),
            ),
            ("cascades", 0.25, small_cascade(), None),
        ];
        for (what, radius, cascade, albedo) in cases {
            let (worst_ao, outside) = validated(|ctx| {
                let options = HostOptions {
                    estimator: Estimator::Sphere,
                    cascade,
                    albedo,
                    ..HostOptions::default()
                };
                let mut r = renderer(ctx, &scene, radius, options);
                assert_eq!(r.module().cascade().scrolls(), what == "cascades");
                let (ao, points) = surface_queries(&mut r, &camera);
                assert!(points.len() > 1000, "{name}: the view shows the scene");
                let values = run(&mut r, &camera, &points);
                assert!(
                    values.iter().any(|v| v.ao < 0.9),
                    "{name}: the view shows occlusion"
                );
                (
                    worst(&points, &values, |i| ao[i]),
                    outside_level0(&r, &points),
                )
            });
            eprintln!(
                "{name}, {what}: worst |query - pass| {worst_ao}, {outside} points off level 0"
            );
            assert!(
                worst_ao <= TOLERANCE,
                "{name}, {what}: the query differs from the AO pass by {worst_ao}"
            );
            if what == "cascades" {
                assert!(
                    outside > 20,
                    "{name}: the coarse level is read ({outside} points)"
                );
            }
        }
    }
}

#[test]
fn the_cosine_query_equals_the_ao_pass_samples_and_their_mean_is_the_whole_set() {
    for name in ["default", "room"] {
        let scene = Scene::builtin(name).unwrap();
        let camera = Camera::of_scene(&scene);
        let cases = [
            ("single grid", scene.defaults.radius, CascadeDesc::default()),
            ("cascades", 0.25, small_cascade()),
        ];
        for (what, radius, cascade) in cases {
            let (phase_worst, mean_worst) = validated(|ctx| {
                let options = HostOptions {
                    estimator: Estimator::Cosine { directions: 6 },
                    cascade,
                    ..HostOptions::default()
                };
                let mut r = renderer(ctx, &scene, radius, options);
                let samples = r.render_samples(&camera).expect("samples");
                let (_, points) = surface_queries(&mut r, &camera);
                // Each pixel's own phase, as the AO pass marches it: (x & 3) + 4 (y & 3).
                let phased: Vec<(usize, QueryPoint)> = points
                    .iter()
                    .map(|&(i, q)| {
                        let (x, y) = (i as u32 % SIZE, i as u32 / SIZE);
                        let phase = ((x & 3) + 4 * (y & 3), 16);
                        (i, QueryPoint { phase, ..q })
                    })
                    .collect();
                let values = run(&mut r, &camera, &phased);
                let phase_worst = worst(&phased, &values, |i| samples[i][0]);
                // The sixteen phases at one point average to the whole set.
                let all = run(&mut r, &camera, &points);
                let sixteenths: Vec<Vec<QueryValue>> = (0..16)
                    .map(|k| {
                        let list: Vec<(usize, QueryPoint)> = points
                            .iter()
                            .map(|&(i, q)| {
                                (
                                    i,
                                    QueryPoint {
                                        phase: (k, 16),
                                        ..q
                                    },
                                )
                            })
                            .collect();
                        run(&mut r, &camera, &list)
                    })
                    .collect();
                let mean_worst = (0..points.len())
                    .map(|p| {
                        let mean = sixteenths.iter().map(|q| q[p].ao).sum::<f32>() / 16.0;
                        (mean - all[p].ao).abs()
                    })
                    .fold(0.0, f32::max);
                (phase_worst, mean_worst)
            });
            eprintln!("{name}, {what}: worst |phase query - sample| {phase_worst}, phases' mean {mean_worst}");
            assert!(
                phase_worst <= TOLERANCE,
                "{name}, {what}: the phase query differs from the AO pass's sample by {phase_worst}"
            );
            assert!(
                mean_worst <= 1.0e-5,
                "{name}, {what}: phases' mean off by {mean_worst}"
            );
        }
    }
}

#[test]
fn the_bent_normal_query_equals_the_ao_pass_bent_normals() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    for (radius, cascade) in [
        (scene.defaults.radius, CascadeDesc::default()),
        (0.25, small_cascade()),
    ] {
        let worst_component = validated(|ctx| {
            let options = HostOptions {
                estimator: Estimator::Sphere,
                bent_normal_format: Some(vk::Format::R32G32B32A32_SFLOAT),
                cascade,
                ..HostOptions::default()
            };
            let mut r = renderer(ctx, &scene, radius, options);
            let (_, points) = surface_queries(&mut r, &camera);
            let values = run(&mut r, &camera, &points);
            let bent = r.read_bent_normals().expect("bent normals");
            let mut differs = 0.0f32;
            for ((i, _), v) in points.iter().zip(&values) {
                for (queried, pass) in v.bent_normal.iter().zip(bent[*i]) {
                    differs = differs.max((queried - pass).abs());
                }
            }
            differs
        });
        eprintln!("bent normals: worst component {worst_component}");
        assert!(
            worst_component <= TOLERANCE,
            "bent normals differ by {worst_component}"
        );
    }
}

/// The sphere estimator's empty fraction of the ball of `radius` voxels about `c` (voxels),
/// as `slicemap_ao_point` sums it (column chords, the AO pass's windows).
fn cpu_ball(bits: &slicemap_ao::tooling::SlicemapBits, slices: u32, c: DVec3, radius: f64) -> f64 {
    let shape = bits.layout.shape();
    let (stride, window) = (shape.stride as f64, shape.bits as f64);
    let windows = ((stride + 2.0 * radius) / window).ceil().max(1.0);
    let layer0 = ((c.z - radius) / stride).floor();
    let cw = (c.z - layer0 * stride).clamp(radius, windows * window - radius - 1.0 / 64.0);
    let first = layer0 * stride;
    let filled = |i: i64, j: i64, s: i64| {
        let (w, h) = bits.columns;
        i >= 0
            && j >= 0
            && s >= 0
            && i < w as i64
            && j < h as i64
            && s < slices as i64
            && bits.get(i as u32, j as u32, s as u32)
    };
    let reach = (radius + 0.5).ceil() as i64 - 1;
    let (ci, cj) = (c.x.floor() as i64, c.y.floor() as i64);
    let (mut total, mut occupied) = (0.0, 0.0);
    for j in cj - reach..=cj + reach {
        for i in ci - reach..=ci + reach {
            let (du, dv) = (i as f64 + 0.5 - c.x, j as f64 + 0.5 - c.y);
            let h2 = radius * radius - du * du - dv * dv;
            if h2 <= 0.0 {
                continue;
            }
            let h = h2.sqrt();
            total += 2.0 * h;
            let (w0, w1) = (cw - h, cw + h);
            for r in w0.floor() as i64..=w1.floor() as i64 {
                if filled(i, j, (first + r as f64) as i64) {
                    occupied += (w1.min(r as f64 + 1.0) - w0.max(r as f64)).max(0.0);
                }
            }
        }
    }
    if total > 0.0 {
        (1.0 - occupied / total).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// The cosine estimator's point query on the CPU, in the shader's f32 arithmetic: the share of
/// `count` directions of a spherical Fibonacci set along which the march from `c` (voxels)
/// meets no filled voxel within 2R.
fn cpu_march(
    bits: &slicemap_ao::tooling::SlicemapBits,
    slices: u32,
    c: DVec3,
    radius: f32,
    count: u32,
) -> f32 {
    let steps = Estimator::cosine_steps(radius);
    let step_length = 2.0 * radius / steps as f32;
    let (w, h) = bits.columns;
    let filled = |v: glam::Vec3| {
        let (i, j, s) = (v.x as i64, v.y as i64, v.z as i64);
        i >= 0
            && j >= 0
            && s >= 0
            && i < w as i64
            && j < h as i64
            && s < slices as i64
            && bits.get(i as u32, j as u32, s as u32)
    };
    let visible = (0..count)
        .filter(|&k| {
            let z = 1.0 - (2.0 * k as f32 + 1.0) / count as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = 2.399_963_3 * k as f32;
            let step = glam::Vec3::new(r * phi.cos(), r * phi.sin(), z) * step_length;
            let mut q = c.as_vec3();
            !(0..steps).any(|_| {
                q += step;
                filled(q.floor())
            })
        })
        .count();
    visible as f32 / count as f32
}

#[test]
fn the_point_query_is_one_in_free_space_zero_inside_solids_and_the_cpu_ball_between() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    for estimator in [Estimator::Sphere, Estimator::Cosine { directions: 6 }] {
        validated(|ctx| {
            let options = HostOptions {
                estimator,
                ..HostOptions::default()
            };
            // R = 0.25 of two voxels: the scene's solids hold balls of R + 1 voxels.
            let radius = 2.0;
            let mut r = renderer_k(ctx, &scene, 0.25, radius, options);
            let grid = r.grid;
            let bits = r.voxelize_and_read().expect("slicemap");
            let world_from_voxel = grid.voxel_from_world().inverse();
            let (u, v) = grid.raster();
            let slices = grid.slices();
            // Every voxel centre on a coarse lattice: inside (all of the ball's voxels filled),
            // free (none within 2R + 1), or neither.
            let mut inside = Vec::new();
            let mut free = Vec::new();
            let mut between = Vec::new();
            // Inside: every voxel within R + 1 filled (the ball, and every march's first
            // sample, a voxel out); free: none within 2R + 2 along any axis (the march's
            // reach).
            let (near, far) = (radius as i64 + 1, 2 * radius as i64 + 2);
            let filled = |i: i64, j: i64, s: i64| {
                i >= 0
                    && j >= 0
                    && s >= 0
                    && i < u as i64
                    && j < v as i64
                    && s < slices as i64
                    && bits.get(i as u32, j as u32, s as u32)
            };
            for s in (0..slices as i64).step_by(3) {
                for j in (0..v as i64).step_by(3) {
                    for i in (0..u as i64).step_by(3) {
                        let (mut any, mut all) = (false, true);
                        for a in -far..=far {
                            for b in -far..=far {
                                for c in -far..=far {
                                    let f = filled(i + a, j + b, s + c);
                                    any |= f;
                                    if a * a + b * b + c * c <= near * near {
                                        all &= f;
                                    }
                                }
                            }
                        }
                        let c = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, s as f64 + 0.5);
                        match (any, all) {
                            (_, true) => inside.push(c),
                            (false, _) => free.push(c),
                            _ => between.push(c),
                        }
                    }
                }
            }
            let counts = (inside.len(), free.len(), between.len());
            assert!(counts.0 > 0 && counts.1 > 0 && counts.2 > 50, "{counts:?}");
            let world: Vec<QueryPoint> = inside
                .iter()
                .chain(&free)
                .chain(&between)
                .map(|c| QueryPoint::point(world_from_voxel.transform_point3(*c)))
                .collect();
            let values = r.render_and_query(&camera, &world).expect("queries").1;
            let (vi, rest) = values.split_at(inside.len());
            let (vf, vb) = rest.split_at(free.len());
            assert!(
                vi.iter().all(|q| q.ao <= 1.0e-5),
                "{estimator:?}: inside solids reads 0"
            );
            assert!(
                vf.iter().all(|q| q.ao == 1.0),
                "{estimator:?}: free space reads 1"
            );
            assert!(
                vb.iter().any(|q| q.ao > 0.05 && q.ao < 0.95),
                "{estimator:?}: partial"
            );
            if let Estimator::Cosine { directions } = estimator {
                let differs = between
                    .iter()
                    .zip(vb)
                    .filter(|(c, q)| {
                        (q.ao - cpu_march(&bits, slices, **c, radius as f32, 16 * directions)).abs()
                            > 1.0e-3
                    })
                    .count();
                // (f32 sample positions landing on a voxel face may round either way.)
                assert!(
                    differs * 100 <= between.len(),
                    "{differs} of {} points differ from the CPU",
                    between.len()
                );
            }
            if estimator == Estimator::Sphere {
                // (Balls that reach below the grid are left out: the AO pass reads no window
                // layer below the grid's first, so the bottom slices read as empty there, and
                // the query reads what the pass reads.)
                let worst = between
                    .iter()
                    .zip(vb)
                    .filter(|(c, _)| c.z >= radius)
                    .map(|(c, q)| (q.ao as f64 - cpu_ball(&bits, slices, *c, radius)).abs())
                    .fold(0.0, f64::max);
                assert!(
                    worst <= 1.0e-3,
                    "the point query differs from the CPU by {worst}"
                );
            }
        });
    }
}

/// `query_bindings`' contract on a host of its own: it needs the open frame and a slicemap,
/// returns the same set when asked again, refuses once another repack changed the slicemap,
/// records its own barrier when no AO pass ran, and keeps its layout across `set_radius`.
#[test]
fn query_bindings_needs_the_open_frame_and_follows_the_latest_slicemap() {
    use common::rig::{module_desc, Rig};
    use slicemap_ao::tooling::QueryProbe;
    let scene = Scene::builtin("default").unwrap();
    validated(|ctx| {
        let desc = module_desc(&scene, 32, 32, 2);
        let mut rig = Rig::new(ctx, &scene, &desc);
        let layout = rig.module.query_set_layout();
        let mut probe = QueryProbe::new(ctx, &rig.module).unwrap();
        let above = QueryPoint::point(DVec3::new(0.0, 2.9, 0.0));
        let in_box = QueryPoint::point(DVec3::new(1.15, 0.75, -0.85));
        for (slot, with_ao) in [(0, false), (1, true), (0, true)] {
            let cmd = rig.submit.begin().unwrap();
            // SAFETY: `cmd` was just begun, the slot's last frame was waited for; the probe's
            // buffers outlive the wait.
            unsafe {
                assert!(
                    rig.module.query_bindings(cmd, slot).is_err(),
                    "no open frame"
                );
                rig.module.begin_frame(cmd, slot).unwrap();
                if with_ao {
                    let inputs = rig.own_inputs(cmd);
                    rig.module.record_frame(cmd, slot, &inputs).unwrap();
                } else {
                    // Voxelize and repack only: the query records the slicemap's barrier.
                    rig.module.record_voxelize(cmd, slot).unwrap();
                    rig.module.record_repack(cmd, slot).unwrap();
                }
                let q = rig.module.query_bindings(cmd, slot).unwrap();
                assert_eq!(q.set_layout, layout);
                assert_eq!(rig.module.query_bindings(cmd, slot).unwrap(), q, "same set");
                probe.record(cmd, &q, &[above, in_box]).unwrap();
            }
            rig.submit.submit_and_wait().unwrap();
            rig.module.frame_submitted(slot).unwrap();
            let values = probe.read(2).unwrap();
            assert_eq!(values[0].ao, 1.0, "free air above the scene");
            assert!(values[1].ao < 0.05, "inside the box: {}", values[1].ao);
        }
        // The set handed out for the last frame's slicemap, then a repack in this frame.
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: as above.
        unsafe {
            rig.module.begin_frame(cmd, 1).unwrap();
            rig.module.query_bindings(cmd, 1).unwrap();
            rig.module.record_voxelize(cmd, 1).unwrap();
            rig.module.record_repack(cmd, 1).unwrap();
            assert!(
                rig.module.query_bindings(cmd, 1).is_err(),
                "the set may be bound"
            );
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(1).unwrap();
        rig.module.set_radius(0.4, 4.0).unwrap();
        assert_eq!(
            rig.module.query_set_layout(),
            layout,
            "the layout outlives set_radius"
        );
    });
}

/// Plates thinner than cascade level 1's voxel but not level 0's: level 1 draws them as their
/// jittered mid-surface, whose voxels reach up to a whole voxel past the top face, where a
/// solid's reach half a voxel. The sphere, lifted there by a whole voxel of that level, reads
/// their tops as the open plane they are: 1. (Lifted by half a voxel, the plates whose top lies
/// less than half a voxel below a voxel centre read down to 0.988.)
#[test]
fn the_sphere_reads_one_on_plates_thinner_than_a_coarse_voxel() {
    let mut objects = vec![cuboid(
        "ground",
        DVec3::new(-30.0, -1.0, -30.0),
        DVec3::new(30.0, 0.0, 30.0),
    )];
    // Level 0's voxel is 0.125, level 1's 0.25: plates 0.15 thick above the ground, their tops
    // an eighth of level 1's voxel apart, at every phase across it.
    let plates = 8;
    let top = |k: usize| 0.2 + 0.25 * k as f64 / plates as f64;
    let plate_z = |k: usize| -10.5 + 2.6 * k as f64;
    for k in 0..plates {
        objects.push(cuboid(
            &format!("plate {k}"),
            DVec3::new(6.0, top(k) - 0.15, plate_z(k)),
            DVec3::new(8.0, top(k), plate_z(k) + 2.0),
        ));
    }
    let scene = common::scene(objects, 0.5);
    let camera = Camera {
        eye: DVec3::new(-6.0, 3.0, 0.0),
        target: DVec3::new(8.0, 0.0, 0.0),
        up: DVec3::Y,
        fovy_degrees: 60.0,
        ortho_height: None,
    };
    // On each top, 6 x 6 points at steps of 0.26 (across level 1's voxels at many phases), the
    // nearest 0.35 from its edges.
    let points: Vec<(usize, QueryPoint)> = (0..plates)
        .flat_map(|k| {
            (0..36).map(move |i| {
                let p = DVec3::new(
                    6.35 + 0.26 * (i % 6) as f64,
                    top(k),
                    plate_z(k) + 0.35 + 0.26 * (i / 6) as f64,
                );
                (i, QueryPoint::surface(p, DVec3::Y))
            })
        })
        .collect();
    let (darkest, outside) = validated(|ctx| {
        let options = HostOptions {
            estimator: Estimator::Sphere,
            cascade: small_cascade(),
            ..HostOptions::default()
        };
        let mut r = renderer(ctx, &scene, 0.5, options);
        assert!(r.module().cascade().scrolls(), "cascaded");
        let values = run(&mut r, &camera, &points);
        let darkest = values.iter().map(|v| v.ao).fold(1.0, f32::min);
        // Level 1's window holds every point with its sphere.
        let held = depth_in_level(&r, 1, &points).into_iter().all(|d| d > 4.0);
        assert!(held, "level 1's window holds the plates");
        (darkest, outside_level0(&r, &points))
    });
    eprintln!("plates: darkest {darkest}, {outside} points off level 0");
    assert!(outside > 250, "level 1 reads the plates ({outside} points)");
    assert!(darkest >= 1.0 - 1e-6, "a plate's top reads {darkest}");
}
