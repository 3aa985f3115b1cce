//! Orthographic cameras: the G-buffer against the CPU's parallel rays, the volumetric AO against
//! the exact reference, and reversed against standard Z.

mod common;

use common::validated;
use slicemap_ao::tooling::host::gbuffer::GBufferLayout;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::reference::ao::{references, ReferenceOptions};
use slicemap_ao::tooling::report::error_stats;
use slicemap_ao::tooling::{Camera, Scene, Settings, SlicemapAo};
use slicemap_ao::Motion;

const SIZE: u32 = 64;

/// The scene's camera made orthographic, half as tall as the perspective view is at the target
/// (the floor fills the image).
fn ortho_camera(scene: &Scene) -> Camera {
    let c = Camera::of_scene(scene);
    let distance = (c.target - c.eye).length();
    Camera {
        ortho_height: Some(distance * (c.fovy_degrees.to_radians() * 0.5).tan()),
        ..c
    }
}

fn settings(scene: &Scene) -> Settings {
    Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: 4.0,
        width: SIZE,
        height: SIZE,
    }
}

#[test]
fn orthographic_depth_and_ao_match_the_references() {
    let scene = Scene::builtin("default").unwrap();
    let camera = ortho_camera(&scene);
    let k = 4.0;
    let (ao, depth) = validated(|ctx| {
        let mut r = SlicemapAo::new(ctx, &scene, settings(&scene)).unwrap();
        let (ao, depth, _) = r.render_with_depth(&camera).unwrap();
        (ao, depth)
    });
    let options = ReferenceOptions {
        rays: 1,
        ..Default::default()
    };
    let refs = references(&scene, &camera, SIZE, SIZE, scene.defaults.radius, &options).unwrap();

    // Depth: the G-buffer's linear depth against the distance along the CPU's parallel ray
    // from the near plane, where both see geometry away from silhouettes.
    let bounds = scene.bounds();
    let (near, far) = (camera.near_plane(&bounds), camera.far_plane(&bounds));
    let (mut compared, mut worst, mut coverage_differs) = (0, 0.0f64, 0);
    for ((s, d), silhouette) in refs.surface.iter().zip(&depth).zip(&refs.silhouette) {
        match s {
            Some(s) if !silhouette => {
                let gpu = (1.0 - *d as f64) * (far - near);
                worst = worst.max((gpu - s.distance).abs());
                compared += 1;
            }
            Some(_) => {}
            None => coverage_differs += (*d != 0.0) as usize,
        }
    }
    eprintln!("ortho depth: {compared} pixels, worst |gpu - cpu| {worst:.2e} (far - near {:.2}); {coverage_differs} background pixels with depth", far - near);
    assert!(compared > 2000);
    // f32 depth over [near, far] is good to about 1e-7 of the range; rasterized depth is
    // interpolated exactly at the pixel centre, so a few ulps of the range bound it.
    assert!(worst <= 1e-5 * (far - near), "depth off by {worst}");
    assert_eq!(coverage_differs, 0);

    // AO: the perspective test's bounds (tests/references.rs), for the same reasons.
    let stats = error_stats(&ao, &refs.exact, &refs.silhouette).expect("pixels to count");
    let n = refs.silhouette.iter().filter(|s| !**s).count();
    let (mae, p99, bias) = (stats.mae, stats.p99, stats.bias);
    eprintln!(
        "ortho volumetric K = 4 vs exact: {n} pixels, MAE {mae:.4}, p99 {p99:.4}, bias {bias:+.4}"
    );
    assert!(n > 1000);
    assert!(p99 <= 0.375 / k + 0.02, "p99 {p99}");
    assert!(mae <= 0.01, "MAE {mae}");
    assert!(bias.abs() <= 0.01, "bias {bias}");
}

#[test]
fn orthographic_standard_z_gives_the_reversed_z_ao() {
    let scene = Scene::builtin("default").unwrap();
    let camera = ortho_camera(&scene);
    let [reversed, standard] = [true, false].map(|reversed_z| {
        let options = HostOptions {
            gbuffer: GBufferLayout {
                reversed_z,
                ..GBufferLayout::default()
            },
            ..HostOptions::default()
        };
        validated(|ctx| {
            let mut r = SlicemapAo::with_options(
                ctx,
                &scene,
                settings(&scene),
                |_| Motion::Dynamic,
                options,
            )
            .unwrap();
            r.render(&camera).unwrap().0
        })
    });
    assert!(reversed.iter().any(|a| *a < 0.8));
    let mut d: Vec<f64> = reversed
        .iter()
        .zip(&standard)
        .map(|(a, b)| (a - b).abs() as f64)
        .collect();
    d.sort_by(f64::total_cmp);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let p99 = d[d.len() * 99 / 100];
    eprintln!("ortho standard vs reversed Z: mean {mean:.5}, p99 {p99:.5}");
    // The bounds of the perspective case in tests/host_inputs.rs.
    assert!(mean <= 1e-4 && p99 <= 1e-3, "mean {mean}, p99 {p99}");
}

#[test]
fn orthographic_rays_are_parallel_and_evenly_spaced() {
    let scene = Scene::builtin("default").unwrap();
    let camera = ortho_camera(&scene);
    let h = camera.ortho_height.unwrap();
    let bounds = scene.bounds();
    let inv = camera.world_from_clip(2.0, &bounds);
    let (o0, d0) = camera.ray(&inv, glam::DVec2::new(-1.0, -1.0));
    let (o1, d1) = camera.ray(&inv, glam::DVec2::new(1.0, 1.0));
    assert!((d0 - d1).length() < 1e-12);
    // Corner to corner: the view volume's diagonal, h tall and 2h wide.
    let diagonal = (o1 - o0).length();
    assert!((diagonal - h * 5f64.sqrt()).abs() < 1e-9 * h, "{diagonal}");
    // The origins lie on the near plane, perpendicular to the rays.
    assert!((o1 - o0).dot(d0).abs() < 1e-9 * h);
    let near = camera.near_plane(&bounds);
    assert!(((o0 - camera.eye).dot(d0) - near).abs() < 1e-9 * near.max(1.0));
}
