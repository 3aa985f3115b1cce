//! The screen-space baselines on the same G-buffer, on lavapipe under validation.

mod common;

use common::validated;
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::baselines::ssao::SsaoParams;
use slicemap_ao::tooling::reference::ao::Tracer;
use slicemap_ao::tooling::{Camera, Method, Scene, Settings, SlicemapAo};

fn render(scene: &Scene, method: Method, size: u32) -> Vec<f32> {
    validated(|ctx| {
        let settings = Settings {
            radius: scene.defaults.radius,
            voxels_per_radius: 4.0,
            width: size,
            height: size,
        };
        let mut r = SlicemapAo::with_method(ctx, scene, settings, method).expect("renderer");
        // Two frames: the second runs after the first's barriers and tracked state.
        r.render(&Camera::of_scene(scene)).expect("render");
        r.render(&Camera::of_scene(scene)).expect("render").0
    })
}

const METHODS: [Method; 2] = [
    Method::Ssao(SsaoParams { samples: 16 }),
    Method::Gtao(GtaoParams {
        slices: 3,
        steps: 3,
    }),
];

#[test]
fn an_open_plane_is_unoccluded() {
    let scene = Scene::builtin("plane").unwrap();
    for method in METHODS {
        let ao = render(&scene, method, 48);
        let worst = ao.iter().cloned().fold(1.0f32, f32::min);
        let mean = ao.iter().map(|a| *a as f64).sum::<f64>() / ao.len() as f64;
        eprintln!(
            "{}: open plane: worst pixel {worst}, mean {mean:.4}",
            method.name()
        );
        // GTAO integrates each slice in closed form against the normal projected into it; on a
        // plane tilted to the view ray a slice's visibility is 1 only on average over slice
        // directions, so with 3 slices single pixels may read a little dark (measured 0.982),
        // and values over 1 are clamped. SSAO's samples above a plane are never occluded.
        assert!(worst >= 0.97, "{}: worst pixel {worst}", method.name());
        assert!(mean >= 0.995, "{}: mean {mean}", method.name());
    }
}

#[test]
fn floor_next_to_the_wall_is_darker_than_far_from_it() {
    let scene = Scene::builtin("wall").unwrap();
    let r = scene.defaults.radius;
    let size = 64;
    let points =
        Tracer::new(&scene).surface_points(&Camera::of_scene(&scene), size, size, &scene.bounds());
    for method in METHODS {
        let ao = render(&scene, method, size);
        let (mut near, mut far) = (Vec::new(), Vec::new());
        for (p, a) in points.iter().zip(&ao) {
            let Some(p) = p else { continue };
            let d = -p.position.x;
            if p.position.y.abs() > 1e-6 || p.position.z.abs() > 3.0 || d < 0.0 {
                continue;
            }
            if d < 0.25 * r {
                near.push(*a as f64);
            } else if d > 2.5 * r {
                far.push(*a as f64);
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (n, f) = (mean(&near), mean(&far));
        eprintln!(
            "{}: floor AO {n:.3} at the wall, {f:.3} beyond 2.5R",
            method.name()
        );
        assert!(near.len() > 20 && far.len() > 20);
        assert!(f > 0.97, "{}: far floor {f}", method.name());
        assert!(
            n < f - 0.15,
            "{}: no occlusion at the wall ({n} vs {f})",
            method.name()
        );
    }
}

#[test]
fn quality_parameters_out_of_range_are_errors() {
    let scene = Scene::builtin("plane").unwrap();
    validated(|ctx| {
        let settings = Settings {
            radius: 0.5,
            voxels_per_radius: 4.0,
            width: 8,
            height: 8,
        };
        for method in [
            Method::Ssao(SsaoParams { samples: 0 }),
            Method::Ssao(SsaoParams { samples: 100_000 }),
            Method::Gtao(GtaoParams {
                slices: 0,
                steps: 3,
            }),
            Method::Gtao(GtaoParams {
                slices: 3,
                steps: 1000,
            }),
        ] {
            assert!(
                SlicemapAo::with_method(ctx, &scene, settings, method).is_err(),
                "{method:?} accepted"
            );
        }
    });
}
