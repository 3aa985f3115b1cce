//! AO against analytic values, on lavapipe under validation.

mod common;

use common::{camera_of, pixel_rays, rotated, scene, validated};
use glam::DVec3;
use slicemap_ao::tooling::scene::{cuboid, uv_sphere, Scene};
use slicemap_ao::tooling::{Settings, SlicemapAo};
use slicemap_ao::SliceGrid;

/// Renders `scene` from its default camera; returns AO per pixel and the world ray through
/// each pixel's centre (origin, direction).
fn render(
    scene: &Scene,
    size: u32,
    voxels_per_radius: f64,
) -> (Vec<f32>, Vec<(DVec3, DVec3)>, SliceGrid) {
    validated(|ctx| {
        let settings = Settings {
            radius: scene.defaults.radius,
            voxels_per_radius,
            width: size,
            height: size,
        };
        let mut r = SlicemapAo::new(ctx, scene, settings).expect("renderer");
        let camera = camera_of(scene);
        let (ao, _) = r.render(&camera).expect("render");
        let rays = pixel_rays(&r, &camera);
        (ao, rays, r.grid)
    })
}

#[test]
fn open_plane_is_exactly_one() {
    let (ao, _, _) = render(&Scene::builtin("plane").unwrap(), 64, 4.0);
    let worst = ao.iter().cloned().fold(1.0f32, f32::min);
    assert_eq!(
        worst, 1.0,
        "an open floor must give AO = 1 everywhere (worst pixel {worst})"
    );
}

#[test]
fn convex_solids_alone_are_unoccluded_at_any_orientation() {
    // Every tangent sphere of a convex solid lies outside it: AO = 1 exactly, whatever the
    // orientation of its faces against the voxel grid (the surface's own voxels must not count).
    for (k, angle) in [0.3f64, 0.9, 1.7].iter().enumerate() {
        let b = rotated(
            cuboid(
                "box",
                DVec3::new(-1.0, -0.6, -0.8),
                DVec3::new(1.1, 0.7, 0.9),
            ),
            DVec3::new(1.0, 2.0, -0.7),
            *angle,
        );
        let s = uv_sphere("sphere", DVec3::new(4.0, 0.3 * k as f64, 0.0), 1.0, 32, 16);
        for object in [b, s] {
            let mut sc = scene(vec![object], 0.3);
            let c = sc.bounds().centre();
            sc.defaults.target = c;
            sc.defaults.eye = c + DVec3::new(3.0, 2.5, 4.0);
            let (ao, _, _) = render(&sc, 48, 4.0);
            let worst = ao.iter().cloned().fold(1.0f32, f32::min);
            assert_eq!(
                worst, 1.0,
                "convex solid at angle {angle}: worst AO {worst}"
            );
        }
    }
}

/// AO of a point on a floor at distance d from a wall: the tangent sphere loses the cap
/// beyond the wall, h = max(0, R - d).
fn wall_ao(d: f64, r: f64) -> f64 {
    let h = (r - d).max(0.0);
    1.0 - h * h * (3.0 * r - h) / (4.0 * r * r * r)
}

struct Profile {
    pixels: usize,
    d_range: (f64, f64),
    /// Against the true wall.
    max_error: f64,
    mean_error: f64,
    bias: f64,
    /// Against the wall where the voxel grid puts it: the first column whose centre is inside.
    max_error_quantized: f64,
}

/// The floor of `builtin:wall` with the wall face moved to x = `wall_x` (floor top at y = 0)
/// against the analytic profile, over pixels whose point is within R of the wall and away from
/// its ends.
///
/// With `across_depth`, the floor and wall are made narrow in x so that x becomes the
/// slicemap's depth axis: the wall's face then cuts the voxel columns (voxels as boxes along w)
/// instead of lying between them (columns as points).
fn wall_profile(wall_x: f64, voxels_per_radius: f64, across_depth: bool) -> Profile {
    let base = Scene::builtin("wall").unwrap();
    let (floor, wall) = if across_depth {
        (
            cuboid(
                "floor",
                DVec3::new(wall_x - 0.9, -0.5, -4.0),
                DVec3::new(wall_x, 0.0, 4.0),
            ),
            cuboid(
                "wall",
                DVec3::new(wall_x, 0.0, -4.0),
                DVec3::new(wall_x + 0.5, 2.0, 4.0),
            ),
        )
    } else {
        (
            base.objects[0].clone(),
            cuboid(
                "wall",
                DVec3::new(wall_x, 0.0, -4.0),
                DVec3::new(wall_x + 1.0, 2.0, 4.0),
            ),
        )
    };
    let mut s = Scene::new(vec![floor, wall]).unwrap();
    s.defaults = base.defaults;
    s.defaults.eye.x = wall_x - 1.0;
    s.defaults.target.x = wall_x - 1.0;
    let r = s.defaults.radius;
    let (ao, rays, grid) = render(&s, 128, voxels_per_radius);
    // The wall fills the voxels whose centres are at or past its face (along a column axis or
    // the depth axis alike), so its voxel face sits on the boundary before the first of them.
    assert_eq!(grid.depth_axis, if across_depth { 0 } else { 1 });
    let first = ((wall_x - grid.origin.x) / grid.voxel - 0.5).ceil();
    let wall_q = grid.origin.x + first * grid.voxel;
    let mut p = Profile {
        pixels: 0,
        d_range: (f64::MAX, f64::MIN),
        max_error: 0.0,
        mean_error: 0.0,
        bias: 0.0,
        max_error_quantized: 0.0,
    };
    for (a, (o, dir)) in ao.iter().zip(&rays) {
        if dir.y >= 0.0 {
            continue;
        }
        let hit = *o + *dir * (-o.y / dir.y);
        let d = wall_x - hit.x;
        if !(0.0..=r).contains(&d)
            || hit.z.abs() > 3.0
            || hit.x < wall_x - 0.85
            || hit.x >= wall_q.min(wall_x)
        {
            continue;
        }
        let e = *a as f64 - wall_ao(d, r);
        p.pixels += 1;
        p.d_range = (p.d_range.0.min(d), p.d_range.1.max(d));
        p.max_error = p.max_error.max(e.abs());
        p.mean_error += e.abs();
        p.bias += e;
        p.max_error_quantized = p
            .max_error_quantized
            .max((*a as f64 - wall_ao(wall_q - hit.x, r)).abs());
    }
    p.mean_error /= p.pixels as f64;
    p.bias /= p.pixels as f64;
    p
}

/// The whole profile, d from 0 to R, at 4 and 8 voxels per radius, with the wall on a voxel
/// boundary and off it.
///
/// Tolerances: a binary voxel grid knows a face only to the nearest voxel boundary, so the
/// wall may move by up to half a voxel (R / 2K); the profile's steepest slope is 0.75 / R (at
/// d = 0), which bounds that part of the error by 0.375 / K. What remains is the quadrature
/// error of summing columns over the cap (measured 0.0105 at K = 4, 0.003 at K = 8): against
/// the wall where the grid puts it, the error must stay within 0.02 (K = 4) and 0.01 (K = 8).
#[test]
fn wall_profile_matches_the_analytic_cap() {
    let cases = [
        (0.0, 4.0),
        (0.0625, 4.0),
        (0.031, 4.0),
        (0.1, 4.0),
        (0.0, 8.0),
        (0.02, 8.0),
    ];
    for ((wall_x, k), across_depth) in cases.iter().flat_map(|c| [(*c, false), (*c, true)]) {
        let p = wall_profile(wall_x, k, across_depth);
        eprintln!(
            "wall at {wall_x}, K = {k}, across depth {across_depth}: {} pixels, d in [{:.3}, {:.3}]; true wall: max {:.4}, mean {:.4}, bias {:+.4}; grid's wall: max {:.4}",
            p.pixels, p.d_range.0, p.d_range.1, p.max_error, p.mean_error, p.bias, p.max_error_quantized
        );
        assert!(
            p.pixels > 500,
            "too few floor pixels near the wall: {}",
            p.pixels
        );
        assert!(
            p.d_range.0 < 0.2 * 0.5 && p.d_range.1 > 0.9 * 0.5,
            "profile not covered: {:?}",
            p.d_range
        );
        let quadrature = if k == 4.0 { 0.02 } else { 0.01 };
        assert!(
            p.max_error_quantized <= quadrature,
            "K = {k}, wall at {wall_x}: {} against the grid's wall",
            p.max_error_quantized
        );
        assert!(
            p.max_error <= 0.375 / k + quadrature,
            "K = {k}, wall at {wall_x}: {} against the true wall",
            p.max_error
        );
    }
}
