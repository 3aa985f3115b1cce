//! The CPU references against analytic values, and the volumetric method against the exact
//! reference on a built-in scene.

mod common;

use common::validated;
use slicemap_ao::tooling::reference::ao::{references, ReferenceOptions, References};
use slicemap_ao::tooling::{Camera, Scene, Settings, SlicemapAo};

/// The tangent sphere's empty fraction at a floor point d from a wall (tests/ao.rs).
fn wall_sphere_ao(d: f64, r: f64) -> f64 {
    let h = (r - d).max(0.0);
    1.0 - h * h * (3.0 * r - h) / (4.0 * r * r * r)
}

/// Cosine-weighted visibility within distance L at a floor point d from a wall taller than L:
/// a cosine-distributed direction projects to a uniform point of the unit disk, and hits the
/// wall when that point's coordinate towards the wall exceeds d / L (a disk segment).
fn wall_ray_traced_ao(d: f64, l: f64) -> f64 {
    let a = (d / l).min(1.0);
    1.0 - (a.acos() - a * (1.0 - a * a).sqrt()) / std::f64::consts::PI
}

struct Errors {
    pixels: usize,
    max: f64,
    mean: f64,
}

/// Floor pixels of `builtin:wall` (wall face at x = 0) within `reach` of the wall, away from
/// its ends: the largest and mean |reference - analytic|.
fn wall_errors(
    refs: &References,
    values: &[f64],
    reach: f64,
    analytic: impl Fn(f64) -> f64,
) -> Errors {
    let mut e = Errors {
        pixels: 0,
        max: 0.0,
        mean: 0.0,
    };
    for (s, v) in refs.surface.iter().zip(values) {
        let Some(s) = s else { continue };
        let d = -s.position.x;
        if s.position.y.abs() > 1e-6 || !(0.0..=reach).contains(&d) || s.position.z.abs() > 3.0 {
            continue;
        }
        let err = (v - analytic(d)).abs();
        e.pixels += 1;
        e.max = e.max.max(err);
        e.mean += err;
    }
    e.mean /= e.pixels.max(1) as f64;
    e
}

#[test]
fn references_match_the_analytic_wall_profiles() {
    let scene = Scene::builtin("wall").unwrap();
    let r = scene.defaults.radius;
    let options = ReferenceOptions {
        rays: 256,
        ..ReferenceOptions::default()
    };
    let refs = references(&scene, &Camera::of_scene(&scene), 64, 64, r, &options).unwrap();
    let exact = wall_errors(&refs, &refs.exact, r, |d| wall_sphere_ao(d, r));
    let l = options.max_distance_in_r * r;
    let traced = wall_errors(&refs, &refs.ray_traced, l, |d| wall_ray_traced_ao(d, l));
    eprintln!(
        "exact: {} pixels, max {:.5}, mean {:.5}; ray-traced ({} rays): {} pixels, max {:.5}, mean {:.5}",
        exact.pixels, exact.max, exact.mean, options.rays, traced.pixels, traced.max, traced.mean
    );
    assert!(exact.pixels > 100 && traced.pixels > 200);
    // The exact reference's only error is the quadrature over columns R / 32 apart (measured
    // 1.2e-4); the ray-traced one is a 256-ray Hammersley estimate (measured max 0.018).
    assert!(
        exact.max < 1e-3,
        "exact reference off the wall profile by {}",
        exact.max
    );
    assert!(
        traced.max < 0.05,
        "ray-traced reference off by {}",
        traced.max
    );
    assert!(
        traced.mean < 0.01,
        "ray-traced reference off by {} on average",
        traced.mean
    );
}

#[test]
fn volumetric_method_is_within_its_bound_of_the_exact_reference() {
    let scene = Scene::builtin("default").unwrap();
    let camera = Camera::of_scene(&scene);
    let (w, h) = (64, 64);
    let r = scene.defaults.radius;
    let k = 4.0;
    let gpu = validated(|ctx| {
        let settings = Settings {
            radius: r,
            voxels_per_radius: k,
            width: w,
            height: h,
        };
        let mut renderer = SlicemapAo::new(ctx, &scene, settings).unwrap();
        renderer.render(&camera).unwrap().0
    });
    let refs = references(
        &scene,
        &camera,
        w,
        h,
        r,
        &ReferenceOptions {
            rays: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let mut errors: Vec<f64> = gpu
        .iter()
        .zip(&refs.exact)
        .zip(&refs.silhouette)
        .filter(|(_, s)| !**s)
        .map(|((g, e), _)| *g as f64 - e)
        .collect();
    let n = errors.len();
    let bias = errors.iter().sum::<f64>() / n as f64;
    let mae = errors.iter().map(|e| e.abs()).sum::<f64>() / n as f64;
    errors.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let p99 = errors[(n * 99) / 100].abs();
    eprintln!("volumetric K = 4 vs exact on builtin:default: {n} pixels, MAE {mae:.4}, p99 {p99:.4}, bias {bias:+.4}");
    // The wall profile's bound (tests/ao.rs): a face is known to half a voxel, the steepest
    // slope of the sphere's empty fraction is 0.75 / R, so quantization costs at most 0.375 / K,
    // plus 0.02 of column quadrature. Most pixels are far from any face: the mean stays well
    // below (measured 0.003).
    assert!(n > 1000);
    assert!(p99 <= 0.375 / k + 0.02, "p99 {p99}");
    assert!(mae <= 0.01, "MAE {mae}");
    assert!(bias.abs() <= 0.01, "bias {bias}");
}
