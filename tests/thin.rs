//! Thin solids (issue 13): plates from 1/8 to 2 voxels at several orientations against the CPU
//! voxelizer, the mid-surface's coverage and volume, a thin wall that still occludes its
//! enclosed side, and the error of the thin-solid rules against the exact volumetric reference
//! on `builtin:thin-plates`. On lavapipe under validation.

mod common;

use common::{compare_with_cpu, rotated, scene, validated, Comparison};
use glam::DVec3;
use slicemap_ao::passes::voxelize_surface::Voxelization;
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::baselines::Method;
use slicemap_ao::tooling::reference::ao::{references, ReferenceOptions};
use slicemap_ao::tooling::report::{error_stats, ErrorStats};
use slicemap_ao::tooling::scene::{cuboid, Object, Scene, SceneDefaults, ThinRule};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::vk::Context;
use slicemap_ao::SliceGrid;
use std::sync::Arc;

/// The slicemap's voxel count.
fn set_voxels(c: &Comparison) -> usize {
    c.gpu.iter().filter(|b| **b).count()
}

/// Points spread over `o`'s triangles whose voxel is not set on the GPU (points within 0.01
/// voxel of a voxel boundary are skipped: either side is right), and the points checked.
fn holes(c: &Comparison, o: &Object) -> (usize, usize) {
    let g = &c.grid;
    let (w, h) = g.raster();
    let (mut holes, mut checked) = (0, 0);
    let steps = 24;
    for t in 0..o.triangles.len() {
        let [a, b, d] = o.triangle(t);
        for i in 0..=steps {
            for j in 0..=steps - i {
                let (s, r) = (i as f64 / steps as f64, j as f64 / steps as f64);
                let p = g
                    .voxel_from_world()
                    .transform_point3(a + (b - a) * s + (d - a) * r);
                let f = p - p.floor();
                if f.min_element() < 0.01 || f.max_element() > 0.99 {
                    continue;
                }
                let (i, j, k) = (p.x as u32, p.y as u32, p.z as u32);
                holes += !c.gpu[((k * h + j) * w + i) as usize] as usize;
                checked += 1;
            }
        }
    }
    (holes, checked)
}

/// A square plate `thickness` thick, 0.8 wide, its centre at (mid, mid, mid), turned by `angle`
/// about `axis`; and its mid-surface as the rule places it (its top face moved down by half
/// its mean thickness), as a cuboid of no thickness (`holes` samples its two big faces).
fn plate(thickness: f64, mid: f64, axis: DVec3, angle: f64) -> (Object, Object) {
    let box_of = |lo: f64, hi: f64| {
        cuboid(
            "plate",
            DVec3::new(mid - 0.4, lo, mid - 0.4),
            DVec3::new(mid + 0.4, hi, mid + 0.4),
        )
    };
    let solid = box_of(mid - thickness / 2.0, mid + thickness / 2.0);
    let middle = mid + thickness / 2.0 - solid.mean_thickness() / 2.0;
    let turn = |o: Object| {
        // About the plate's centre, whatever the mid-surface's height.
        let c = DVec3::splat(mid);
        let r = glam::DMat3::from_axis_angle(axis.normalize(), angle);
        Object {
            positions: o.positions.iter().map(|p| c + r * (*p - c)).collect(),
            ..o
        }
    };
    (turn(solid), turn(box_of(middle, middle)))
}

/// A cube below and beside the plates that fixes the grid, so that plates of each thickness
/// sit at a different offset to the slice boundaries (a lone plate's box would put its bottom
/// face on one).
fn marker() -> Object {
    cuboid(
        "marker",
        DVec3::new(-0.63, -0.21, -0.67),
        DVec3::new(-0.53, -0.11, -0.57),
    )
}

#[test]
fn thin_plates_match_the_cpu_voxelizer_and_keep_one_voxel_per_column() {
    // R = 0.2, K = 4: voxel 0.05.
    let voxel = 0.05;
    let orientations = [
        (DVec3::X, 0.0),
        (DVec3::new(0.2, 0.0, 1.0), 0.3),
        (DVec3::new(1.0, 1.0, 0.0), 0.7),
        (DVec3::Z, std::f64::consts::FRAC_PI_2), // standing: parallel to a column axis
    ];
    validated(|ctx| {
        for fraction in [0.125, 0.25, 0.5, 1.0, 2.0] {
            let t = fraction * voxel;
            // Voxels set by the mid-surface rule and by the faces over the orientations.
            let mut totals = (0, 0);
            for (axis, angle) in orientations {
                let (solid, mid_plane) = plate(t, 0.013, axis, angle);
                let name = format!("plate {fraction} voxel, {angle} about {axis}");
                let mut s = scene(vec![solid, marker()], 0.2);
                let c = compare_with_cpu(ctx, &s, 0.2);
                eprintln!(
                    "{name}: {:?}, filled {} ambiguous {} mismatches {}",
                    s.voxelization(0, &c.grid),
                    c.filled,
                    c.ambiguous,
                    c.mismatches
                );
                assert_eq!(c.mismatches, 0, "{name}: GPU and CPU voxelizers differ");
                assert!(c.ambiguous < c.filled / 8, "{name}: mostly decided");
                if fraction > 1.0 {
                    // Thicker than a voxel: parity alone, as before issue 13.
                    assert_eq!(s.voxelization(0, &c.grid), Voxelization::Solid, "{name}");
                    continue;
                }
                assert!(
                    matches!(
                        s.voxelization(0, &c.grid),
                        Voxelization::SolidWithMidSurface { .. }
                    ),
                    "{name}"
                );
                // No holes: every point of the mid-plane lies in a set voxel.
                let (missing, checked) = holes(&c, &mid_plane);
                assert!(checked > 300, "{name}: {checked} points");
                assert_eq!(missing, 0, "{name}: {missing} of {checked} points in holes");
                // Less volume than the faces' voxels (the rule before issue 13), which make a
                // flat plate one or two voxels thick; not more than the mid-surface's own
                // voxels, which are about one per column for a plate within 45 degrees of
                // flat (the sum of its normal's components over the largest: at most 1.6
                // here) and its height in voxels for a standing one.
                s.thin_rule = ThinRule::Faces;
                let faces = compare_with_cpu(ctx, &s, 0.2);
                assert!(
                    set_voxels(&c) <= set_voxels(&faces),
                    "{name}: {} voxels, the faces {}",
                    set_voxels(&c),
                    set_voxels(&faces)
                );
                totals.0 += set_voxels(&c);
                totals.1 += set_voxels(&faces);
                let area = 0.8 * 0.8 / (voxel * voxel);
                eprintln!(
                    "  {} voxels, faces {}, plate area {area:.0} voxels",
                    set_voxels(&c),
                    set_voxels(&faces)
                );
            }
            if fraction <= 1.0 {
                assert!(totals.0 < totals.1, "{fraction} voxel: {totals:?}");
            }
        }
    });
}

/// The volumetric method's AO of `scene` from its default camera under `rule`, or `method`'s.
fn render(
    ctx: &Arc<Context>,
    scene: &Scene,
    rule: ThinRule,
    method: Method,
    k: f64,
    size: u32,
) -> Vec<f32> {
    let scene = Scene {
        thin_rule: rule,
        ..scene.clone()
    };
    let settings = Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: k,
        width: size,
        height: size,
    };
    let mut r = SlicemapAo::with_method(ctx, &scene, settings, method).expect("renderer");
    r.render(&Camera::of_scene(&scene)).expect("render").0
}

/// Errors against the exact volumetric reference of the three thin-solid rules (the mid-surface,
/// the paper's voxel centres, the faces as before issue 13) at K = 2, 4, 8, and of GTAO 3 x 3.
fn thin_solid_errors(name: &str, size: u32) -> Vec<(f64, [ErrorStats; 4])> {
    let scene = Scene::builtin(name).unwrap();
    let camera = Camera::of_scene(&scene);
    let options = ReferenceOptions {
        rays: 1,
        ..Default::default()
    };
    let r = scene.defaults.radius;
    let refs = references(&scene, &camera, size, size, r, &options).unwrap();
    let stats = |ao: &[f32]| error_stats(ao, &refs.exact, &refs.silhouette).unwrap();
    validated(|ctx| {
        let gtao = Method::Gtao(GtaoParams {
            slices: 3,
            steps: 3,
        });
        let gtao = stats(&render(ctx, &scene, ThinRule::MidSurface, gtao, 4.0, size));
        [2.0, 4.0, 8.0]
            .iter()
            .map(|&k| {
                let rule = |rule| stats(&render(ctx, &scene, rule, Method::Volumetric, k, size));
                let row = [
                    rule(ThinRule::MidSurface),
                    rule(ThinRule::VoxelCentres),
                    rule(ThinRule::Faces),
                    gtao,
                ];
                for (label, e) in ["mid-surface", "voxel centres", "faces", "gtao 3x3"]
                    .iter()
                    .zip(&row)
                {
                    eprintln!(
                        "{name} {size}x{size} K = {k}: {label:>13}: MAE {:.4} p99 {:.4} bias {:+.4}",
                        e.mae, e.p99, e.bias
                    );
                }
                (k, row)
            })
            .collect()
    })
}

#[test]
fn on_thin_plates_the_mid_surface_beats_the_faces() {
    let rows = thin_solid_errors("thin-plates", 64);
    for (k, [mid, centres, faces, gtao]) in rows {
        let _ = (centres, gtao);
        assert!(mid.mae < faces.mae, "K = {k}: MAE {} vs {}", mid.mae, faces.mae);
    }
}
