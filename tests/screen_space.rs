//! The screen-space baselines on the same G-buffer, on lavapipe under validation.

mod common;

use common::validated;
use glam::DMat3;
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::baselines::ssao::SsaoParams;
use slicemap_ao::tooling::reference::ao::{SurfacePoint, Tracer};
use slicemap_ao::tooling::{Camera, Method, Scene, Settings, SlicemapAo};

fn render(scene: &Scene, method: Method, size: u32, camera: &Camera) -> Vec<f32> {
    validated(|ctx| {
        let settings = Settings {
            radius: scene.defaults.radius,
            voxels_per_radius: 4.0,
            width: size,
            height: size,
        };
        let mut r = SlicemapAo::with_method(ctx, scene, settings, method).expect("renderer");
        // Two frames: the second runs after the first's barriers and tracked state.
        r.render(camera).expect("render");
        r.render(camera).expect("render").0
    })
}

/// The scene's camera, and an orthographic one (as tall as the perspective view is at the
/// target) with its eye turned `turn_degrees` about z around the target, with a name for
/// messages.
fn cameras(scene: &Scene, turn_degrees: f64) -> [(&'static str, Camera); 2] {
    let c = Camera::of_scene(scene);
    let distance = (c.target - c.eye).length();
    let turn = DMat3::from_rotation_z(turn_degrees.to_radians());
    let ortho = Camera {
        eye: c.target + turn * (c.eye - c.target),
        ortho_height: Some(2.0 * distance * (c.fovy_degrees.to_radians() * 0.5).tan()),
        ..c
    };
    [("perspective", c), ("orthographic", ortho)]
}

const METHODS: [Method; 3] = [
    Method::Ssao(SsaoParams { samples: 16 }),
    Method::Gtao(GtaoParams {
        slices: 3,
        steps: 3,
        denoise_passes: 0,
    }),
    Method::Gtao(GtaoParams {
        slices: 3,
        steps: 3,
        denoise_passes: 1,
    }),
];

/// The method's name, and whether GTAO's denoiser runs.
fn label(method: &Method) -> String {
    match method {
        Method::Gtao(p) if p.denoise_passes > 0 => "gtao+denoise".into(),
        m => m.name().into(),
    }
}

#[test]
fn an_open_plane_is_unoccluded() {
    let scene = Scene::builtin("plane").unwrap();
    for (view, camera) in cameras(&scene, 0.0) {
        for method in METHODS {
            let ao = render(&scene, method, 48, &camera);
            let worst = ao.iter().cloned().fold(1.0f32, f32::min);
            let mean = ao.iter().map(|a| *a as f64).sum::<f64>() / ao.len() as f64;
            let name = format!("{} ({view})", label(&method));
            eprintln!("{name}: open plane: worst pixel {worst}, mean {mean:.4}");
            // GTAO integrates each slice in closed form against the normal projected into it; on a
            // plane tilted to the view ray a slice's visibility is 1 only on average over slice
            // directions, so with 3 slices single pixels may read a little dark (measured 0.982),
            // and values over 1 are clamped. SSAO's samples above a plane are never occluded.
            assert!(worst >= 0.97, "{name}: worst pixel {worst}");
            assert!(mean >= 0.995, "{name}: mean {mean}");
        }
    }
}

#[test]
fn floor_next_to_the_wall_is_darker_than_far_from_it() {
    let scene = Scene::builtin("wall").unwrap();
    let r = scene.defaults.radius;
    let size = 64;
    // Turned: looking straight down in parallel projection, the wall's face is edge-on and
    // absent from the depth buffer, and SSAO's range check discounts the wall's top 2 units
    // above the floor (measured: 0.853 at the wall; a screen-space failure, not this test's).
    for (view, camera) in cameras(&scene, 30.0) {
        let points = Tracer::new(&scene).surface_points(&camera, size, size, &scene.bounds());
        for method in METHODS {
            let name = format!("{} ({view})", label(&method));
            floor_near_the_wall(&name, &render(&scene, method, size, &camera), &points, r);
        }
    }
}

/// Floor AO within R / 4 of `builtin:wall`'s face against beyond 2.5 R.
fn floor_near_the_wall(name: &str, ao: &[f32], points: &[Option<SurfacePoint>], r: f64) {
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for (p, a) in points.iter().zip(ao) {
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
    eprintln!("{name}: floor AO {n:.3} at the wall, {f:.3} beyond 2.5R");
    assert!(near.len() > 20 && far.len() > 20);
    assert!(f > 0.97, "{name}: far floor {f}");
    assert!(
        n < f - 0.15,
        "{name}: no occlusion at the wall ({n} vs {f})"
    );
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
                ..GtaoParams::default()
            }),
            Method::Gtao(GtaoParams {
                steps: 1000,
                ..GtaoParams::default()
            }),
            Method::Gtao(GtaoParams {
                denoise_passes: 2,
                ..GtaoParams::default()
            }),
        ] {
            assert!(
                SlicemapAo::with_method(ctx, &scene, settings, method).is_err(),
                "{method:?} accepted"
            );
        }
    });
}
