//! Stability: AO in [0, 1] and finite everywhere, a tiny camera move changes the image by a tiny
//! amount, and an object moving across voxel boundaries changes AO in bounded steps (the
//! flicker figure of docs/embedding.md). On lavapipe under validation.

mod common;

use common::{camera_of, open_quad, pixel_rays, scene, validated};
use glam::DVec3;
use slicemap_ao::tooling::scene::{cuboid, Scene};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::Aabb;
use slicemap_ao::Context;
use std::sync::Arc;

fn settings(scene: &Scene, width: u32, height: u32) -> Settings {
    Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: 4.0,
        width,
        height,
    }
}

fn render_on(ctx: &Arc<Context>, scene: &Scene, camera: &Camera, size: u32) -> Vec<f32> {
    let mut r = SlicemapAo::new(ctx, scene, settings(scene, size, size)).expect("renderer");
    r.render(camera).expect("render").0
}

/// A camera on a circle around the scene's target, at angle `a`, looking at it.
fn orbit(s: &Scene, a: f64) -> Camera {
    let d = s.defaults;
    let off = d.eye - d.target;
    let r = (off.x * off.x + off.z * off.z).sqrt();
    Camera {
        eye: d.target + DVec3::new(r * a.cos(), off.y, r * a.sin()),
        ..camera_of(s)
    }
}

/// The built-in scene with an open awning (a surface) over the box, as users' scenes have.
fn scene_with_surface() -> Scene {
    let mut s = Scene::builtin("default").unwrap();
    s.objects.push(open_quad(
        "awning",
        [
            DVec3::new(0.2, 1.9, -1.8),
            DVec3::new(2.1, 1.9, -1.8),
            DVec3::new(2.1, 2.2, 0.1),
            DVec3::new(0.2, 2.2, 0.1),
        ],
    ));
    s
}

#[test]
fn ao_is_finite_and_in_unit_range_from_every_side() {
    // The R16_UNORM image stores NaN as 0, and AO is exactly 0 only when the whole lifted
    // tangent sphere is inside solids, which no visible point of these scenes allows: a NaN
    // anywhere in the estimator would show as a 0.
    let scenes = [
        ("default", Scene::builtin("default").unwrap()),
        ("wall", Scene::builtin("wall").unwrap()),
        ("with a surface", scene_with_surface()),
    ];
    validated(|ctx| {
        for (name, s) in &scenes {
            for k in 0..6 {
                let camera = orbit(s, k as f64 * std::f64::consts::TAU / 6.0 + 0.3);
                let ao = render_on(ctx, s, &camera, 40);
                assert!(ao.iter().all(|a| a.is_finite() && (0.0..=1.0).contains(a)));
                let worst = ao.iter().cloned().fold(1.0f32, f32::min);
                assert!(worst > 0.0, "{name}, view {k}: AO {worst}");
                assert!(
                    ao.iter().any(|&a| a < 0.95),
                    "{name}, view {k}: no occlusion seen"
                );
            }
        }
    });
}

#[test]
fn a_tiny_camera_move_changes_the_image_a_tiny_amount() {
    // The estimator is continuous in the shaded point, and the slicemap does not depend on the
    // camera: moving the eye by 1e-5 of the scene's size moves shaded points by about as much,
    // which changes AO by at most the steepest slope (0.75 / R, the wall profile) times that,
    // plus one R16 step. Only pixels whose ray passes that close to a silhouette or a crease
    // may change more (at most 1%).
    let s = scene_with_surface();
    let camera = camera_of(&s);
    let distance = 1e-5 * s.bounds().diagonal();
    let moved = Camera {
        eye: camera.eye + DVec3::new(1.0, -2.0, 1.5).normalize() * distance,
        ..camera
    };
    let bound = (0.75 / s.defaults.radius * distance + 1.0 / 65535.0) as f32;
    let size = 64;
    let (a, b) = validated(|ctx| {
        (
            render_on(ctx, &s, &camera, size),
            render_on(ctx, &s, &moved, size),
        )
    });
    let diffs: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).collect();
    let mean = diffs.iter().sum::<f32>() / diffs.len() as f32;
    let jumps = diffs.iter().filter(|&&d| d > bound).count();
    let max = diffs.iter().cloned().fold(0.0f32, f32::max);
    eprintln!(
        "tiny move: mean {mean:.2e}, max {max:.2e}, bound {bound:.2e}, pixels over it: {jumps}"
    );
    assert!(mean <= bound, "mean change {mean}");
    assert!(
        jumps * 100 <= diffs.len(),
        "{jumps} pixels changed by over {bound}"
    );
}

/// The ray's entry distance into `b`, if it hits.
fn ray_box(o: DVec3, d: DVec3, b: &Aabb) -> Option<f64> {
    let (t0, t1) = ((b.min - o) / d, (b.max - o) / d);
    let near = t0.min(t1).max_element();
    let far = t0.max(t1).min_element();
    (near <= far && far > 0.0).then_some(near)
}

pub struct Flicker {
    /// Mean over frames of the mean absolute frame-to-frame change over static pixels.
    pub mean: f64,
    /// The largest frame's mean change.
    pub worst_frame: f64,
    /// The largest change of one pixel between two frames.
    pub worst_pixel: f64,
    pub frames: usize,
    /// Frames in which any static pixel changed.
    pub frames_changed: usize,
    pub static_pixels: usize,
}

/// A block sliding over a floor, `step` voxels per frame along x, seen from above. Static
/// pixels: those whose ray hits the floor and misses the block in both frames.
fn flicker(frames: usize, step_voxels: f64) -> Flicker {
    let r = 0.4;
    let k = 4.0;
    let voxel = r / k;
    let floor = cuboid(
        "floor",
        DVec3::new(-3.0, -0.5, -3.0),
        DVec3::new(3.0, 0.0, 3.0),
    );
    let block_at = |f: usize| {
        let x = -0.6 + f as f64 * step_voxels * voxel;
        cuboid(
            "block",
            DVec3::new(x, 0.0, -0.37),
            DVec3::new(x + 0.8, 0.6, 0.41),
        )
    };
    let camera = Camera {
        eye: DVec3::new(0.1, 5.0, 0.3),
        target: DVec3::new(0.0, 0.0, 0.0),
        up: DVec3::NEG_Z,
        fovy_degrees: 40.0,
        ortho_height: None,
    };
    let size = 64;
    let (images, rays) = validated(|ctx| {
        let mut images = Vec::new();
        let mut rays = Vec::new();
        for f in 0..frames {
            // The block's frame extends the floor's box by nothing: the grid stays put.
            let s = scene(vec![floor.clone(), block_at(f)], r);
            let mut renderer =
                SlicemapAo::new(ctx, &s, settings(&s, size, size)).expect("renderer");
            images.push(renderer.render(&camera).expect("render").0);
            rays = pixel_rays(&renderer, &camera);
        }
        (images, rays)
    });
    let boxes: Vec<Aabb> = (0..frames).map(|f| block_at(f).bounds()).collect();
    let floor_box = floor.bounds();
    let mut out = Flicker {
        mean: 0.0,
        worst_frame: 0.0,
        worst_pixel: 0.0,
        frames: frames - 1,
        frames_changed: 0,
        static_pixels: 0,
    };
    for f in 1..frames {
        let (mut sum, mut n) = (0.0, 0);
        for (p, (o, d)) in rays.iter().enumerate() {
            let Some(t) = ray_box(*o, *d, &floor_box) else {
                continue;
            };
            let hits_block = |b: &Aabb| ray_box(*o, *d, b).is_some_and(|tb| tb <= t);
            let on_floor = (*o + *d * t).y > -1e-9;
            if !on_floor || hits_block(&boxes[f - 1]) || hits_block(&boxes[f]) {
                continue;
            }
            let change = (images[f][p] - images[f - 1][p]).abs() as f64;
            sum += change;
            n += 1;
            out.worst_pixel = out.worst_pixel.max(change);
        }
        let m = sum / n as f64;
        out.mean += m / (frames - 1) as f64;
        out.worst_frame = out.worst_frame.max(m);
        out.frames_changed += (sum > 0.0) as usize;
        out.static_pixels = out.static_pixels.max(n);
    }
    out
}

/// The flicker figure of docs/embedding.md: `cargo test --release --test stability flicker -- --nocapture`.
///
/// The block moves 1/8 voxel a frame over 4 voxels. A binary grid moves the block's voxel
/// faces a whole voxel at once, when a face crosses voxel centres: AO changes in steps, never
/// in between. The bound on one pixel's step: a face moving by one voxel (R / K) changes AO by
/// at most the profile's steepest slope (0.75 / R) times that, 0.75 / K, plus the quadrature
/// error (0.02 at K = 4, see tests/ao.rs) on either frame.
#[test]
fn flicker_of_a_block_moving_across_voxels_is_bounded() {
    let k = 4.0;
    let f = flicker(33, 0.125);
    eprintln!(
        "flicker: {} frames, {} static pixels: mean {:.5} per frame, worst frame {:.5}, worst pixel {:.4}, frames with any change {}",
        f.frames, f.static_pixels, f.mean, f.worst_frame, f.worst_pixel, f.frames_changed
    );
    assert!(f.static_pixels > 2000, "{} static pixels", f.static_pixels);
    assert!(
        f.worst_pixel <= 0.75 / k + 2.0 * 0.02,
        "step {}",
        f.worst_pixel
    );
    // Steps happen only when one of the block's two x faces crosses a column centre: twice per
    // voxel travelled (4 voxels: at most 8, plus one for a face that starts on a centre).
    assert!(f.frames_changed <= 9, "{} frames changed", f.frames_changed);
    assert!(f.frames_changed >= 4, "the block's motion must show");
}
