//! Cascade levels placed by what the view sees: aerial views of `builtin:city2km`, the
//! tangent-sphere estimator against the sparse exact reference (whose exact value that
//! reference is) and the cosine estimator against ray-traced AO, and a camera rising through
//! the city. 256 x 256 at a 30 degree field of view: the pixels of a 512 x 512 view at 60
//! degrees, where the city's kerb creases are a pixel or more wide.

mod common;

use common::validated;
use glam::DVec3;
use slicemap_ao::tooling::animation::{self, AnimationDesc};
use slicemap_ao::tooling::host::{HostOptions, Settings};
use slicemap_ao::tooling::open_world::{self, OpenWorldReference};
use slicemap_ao::tooling::reference::sparse::SparseOptions;
use slicemap_ao::tooling::{Camera, Method, Scene};
use slicemap_ao::{CascadeDesc, Context, Estimator};
use std::sync::Arc;

fn options(follow_view: bool, estimator: Estimator) -> HostOptions {
    HostOptions {
        estimator,
        cascade: CascadeDesc {
            follow_view,
            ..CascadeDesc::default()
        },
        ..HostOptions::default()
    }
}

fn camera(height: f64, target: DVec3) -> Camera {
    Camera {
        eye: DVec3::new(0.0, height, 48.0),
        target,
        up: DVec3::Y,
        fovy_degrees: 30.0,
        ortho_height: None,
    }
}

/// E over the image of the volumetric method, after the warm-up frames (the first frame has
/// seen nothing and is placed around the eye): the sphere estimator against the exact
/// reference.
fn e_image(ctx: &Arc<Context>, camera: &Camera, radius: f64, follow_view: bool) -> f64 {
    e_image_of(ctx, camera, radius, follow_view, Estimator::Sphere)
}

/// [`e_image`] of `estimator`, against the reference of its own quantity (ray-traced for the
/// cosine estimator).
fn e_image_of(
    ctx: &Arc<Context>,
    camera: &Camera,
    radius: f64,
    follow_view: bool,
    estimator: Estimator,
) -> f64 {
    volumetric_row(ctx, camera, radius, follow_view, estimator)
        .error
        .e_image
}

/// The volumetric method's row of `open_world::evaluate` at 256 x 256, K = 4.
fn volumetric_row(
    ctx: &Arc<Context>,
    camera: &Camera,
    radius: f64,
    follow_view: bool,
    estimator: Estimator,
) -> open_world::OpenWorldRow {
    let scene = Scene::builtin("city2km").unwrap();
    let settings = Settings {
        radius,
        voxels_per_radius: 4.0,
        width: 256,
        height: 256,
    };
    let rows = open_world::evaluate(
        ctx,
        &scene,
        camera,
        settings,
        &[Method::Volumetric],
        options(follow_view, estimator),
        1,
        &OpenWorldReference::for_estimator(
            estimator,
            SparseOptions::default(),
            open_world::RAY_TRACED_RAYS,
        ),
    )
    .unwrap();
    rows.into_iter().next().unwrap()
}

#[test]
fn aerial_views_hold_what_they_see() {
    validated(|ctx| {
        // 40 up, 35 degrees down at streets 50 to 80 away: eye-centred levels hold no street
        // at level 0 (its slices span 34 to 46 up).
        let forty = camera(40.0, DVec3::new(0.0, 0.0, -9.0));
        let placed = e_image(ctx, &forty, 0.5, true);
        let centred = e_image(ctx, &forty, 0.5, false);
        println!("40 up: E {placed:.4} placed by the view, {centred:.4} centred on the eye");
        // Measured 0.246 and 2.196.
        assert!(placed <= 0.27, "40 up, placed by the view: E {placed}");
        assert!(centred > 0.5, "40 up, centred on the eye: E {centred}");
        // 20 up, 45 degrees down: measured 0.320.
        let twenty = e_image(ctx, &camera(20.0, DVec3::new(0.0, 0.0, 28.0)), 0.5, true);
        println!("20 up: E {twenty:.4}");
        assert!(twenty <= 0.35, "20 up: E {twenty}");
        // 60 up, straight down, R raised to 1 (creases of R = 0.5 are below a pixel there):
        // measured 0.312, most of it on the sidewalks, which this estimator reads too dark at
        // level 0 (their thin-solid voxels lie up to half a voxel above the surface, inside the
        // tangent sphere).
        let sixty = e_image(ctx, &camera(60.0, DVec3::new(0.0, 0.0, 47.9)), 1.0, true);
        println!("60 up: E {sixty:.4}");
        assert!(sixty <= 0.34, "60 up: E {sixty}");
    });
}

#[test]
fn from_above_the_cosine_estimator_against_ray_traced_ao() {
    validated(|ctx| {
        let cosine = Estimator::default();
        assert!(matches!(cosine, Estimator::Cosine { .. }));
        let forty = camera(40.0, DVec3::new(0.0, 0.0, -9.0));
        let placed = e_image_of(ctx, &forty, 0.5, true, cosine);
        let centred = e_image_of(ctx, &forty, 0.5, false, cosine);
        println!(
            "40 up, cosine against ray-traced: E {placed:.4} placed by the view, {centred:.4} centred on the eye"
        );
        // Measured 0.244 and 0.686.
        assert!(placed <= 0.27, "40 up, placed by the view: E {placed}");
        assert!(
            placed < centred,
            "40 up: placed {placed}, centred {centred}"
        );
        // 20 up, 45 degrees down: measured 0.192.
        let twenty = e_image_of(
            ctx,
            &camera(20.0, DVec3::new(0.0, 0.0, 28.0)),
            0.5,
            true,
            cosine,
        );
        println!("20 up, cosine against ray-traced: E {twenty:.4}");
        assert!(twenty <= 0.22, "20 up: E {twenty}");
    });
}

#[test]
fn a_rising_camera_voxelizes_little_and_does_not_flicker() {
    validated(|ctx| {
        let scene = Scene::builtin("city2km").unwrap();
        let settings = Settings {
            radius: 0.5,
            voxels_per_radius: 4.0,
            width: 96,
            height: 96,
        };
        // From 2 to 60 up, 0.5 a frame, looking 30 degrees down.
        let start = camera(2.0, DVec3::new(0.0, 2.0 - 5.0, 48.0 - 8.66));
        for estimator in [Estimator::Sphere, Estimator::default()] {
            let desc = AnimationDesc {
                frames: 116,
                moving: 0,
                dynamic_share: None,
                churn: 0,
                churn_dynamic: false,
                path_radius: 0.0,
                uncached_frames: 4,
                camera_step: Some(DVec3::new(0.0, 0.5, 0.0)),
                camera_turn_degrees: None,
                options: options(true, estimator),
            };
            let report = animation::run(ctx, &scene, &start, settings, &desc).unwrap();
            let median = report.voxelize_cached;
            let full = report.full_voxelize_ms.unwrap();
            let worst_flicker = report.flicker.iter().copied().fold(0.0, f64::max);
            println!(
                "rising, {estimator:?}: voxelize median {median:.3} ms against {full:.3} ms from \
                 scratch; flicker mean {:.5}, worst frame {worst_flicker:.5}",
                report.mean_flicker()
            );
            // Measured on lavapipe: a median of 0.009 to 0.011 ms against 57 to 70 from
            // scratch; flicker, sphere 0.00007 mean and 0.0013 in the worst frame, cosine
            // 0.00055 and 0.0071.
            assert!(median <= 0.25 * full, "median {median} ms, full {full} ms");
            assert!(
                worst_flicker < 0.01,
                "{estimator:?}: worst frame's flicker {worst_flicker}"
            );
        }
    });
}

/// From 50 up over tall buildings, 30 degrees down (512 x 512 at 60 degrees: cosine E 0.319,
/// 0.380 when placement across w counted every pixel): level 0's slices hold the ground, and
/// across w it counts only the pixels within its slices, so it holds the ground seen ahead
/// rather than the roofs 35 up below the eye. The nearest ground seen lies 50 / tan(60 degrees)
/// = 28.9 ahead, at z = 19.1; counting every pixel, level 0 reached back to z = 56.5.
#[test]
fn over_tall_buildings_a_level_on_the_ground_holds_the_ground_ahead() {
    validated(|ctx| {
        let camera = Camera {
            eye: DVec3::new(-81.0, 50.0, 48.0),
            target: DVec3::new(-81.0, 0.0, 48.0 - 50.0 / 30f64.to_radians().tan()),
            up: DVec3::Y,
            fovy_degrees: 60.0,
            ortho_height: None,
        };
        let row = volumetric_row(ctx, &camera, 0.5, true, Estimator::default());
        let level0 = &row.levels[0];
        assert_eq!(level0.depth_axis, 1, "the city's depth axis is up");
        let bottom = level0.origin[1];
        let top = bottom + level0.slices() as f64 * level0.voxel;
        // Along u = z (the axis after w), the window's far side from the eye.
        let (along_z, _) = level0.raster();
        let back = level0.origin[2] + along_z as f64 * level0.voxel;
        println!("level 0: slices {bottom:.2} to {top:.2}, z up to {back:.1}");
        assert!(bottom <= 0.0 && top > 0.15, "level 0 holds the ground");
        // Measured 25.5 (the window's step and the blend band behind the nearest ground).
        assert!(back <= 30.0, "level 0 reaches back to z = {back}");
    });
}
