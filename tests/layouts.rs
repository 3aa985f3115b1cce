//! The brick layouts against the bytes layout (the reference path), the load counter against
//! the analytic count, and half-resolution AO at silhouettes; on lavapipe under validation.

mod common;

use common::{camera_of, pixel_rays, scene, validated};
use glam::DVec3;
use slicemap_ao::tooling::analytic_loads;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::reference::ao::Tracer;
use slicemap_ao::tooling::scene::{cuboid, Scene};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::AoScale;
use slicemap_ao::Motion;
use slicemap_ao::SlicemapLayout;
use std::sync::Arc;

fn settings(scene: &Scene, size: u32, k: f64) -> Settings {
    Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: k,
        width: size,
        height: size,
    }
}

fn options(layout: SlicemapLayout, ao_scale: AoScale) -> HostOptions {
    HostOptions {
        layout,
        ao_scale,
        count_loads: true,
        ..HostOptions::default()
    }
}

fn render(
    ctx: &Arc<slicemap_ao::Context>,
    scene: &Scene,
    settings: Settings,
    options: HostOptions,
) -> Vec<f32> {
    let mut r = SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, options)
        .expect("renderer");
    r.render(&camera_of(scene)).expect("render").0
}

/// Every brick layout gives the bytes layout's AO (the same estimator, read another way) at
/// K = 2 to 8, one and several windows a brick, and stores the same voxels.
#[test]
fn brick_layouts_give_the_reference_ao_and_voxels() {
    validated(|ctx| {
        for name in ["default", "many", "room"] {
            let s = Scene::builtin(name).unwrap();
            for k in [2.0, 3.0, 4.0, 6.0, 8.0] {
                let st = settings(&s, 48, k);
                let reference = render(ctx, &s, st, options(SlicemapLayout::Bytes, AoScale::Full));
                for layout in SlicemapLayout::ALL
                    .into_iter()
                    .filter(|l| l.brick().is_some())
                {
                    let ao = render(ctx, &s, st, options(layout, AoScale::Full));
                    let diffs: Vec<f64> = ao
                        .iter()
                        .zip(&reference)
                        .map(|(a, b)| (*a as f64 - *b as f64).abs())
                        .collect();
                    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
                    let max = diffs.iter().cloned().fold(0.0, f64::max);
                    println!(
                        "{name} K={k} {}: mean |dAO| {mean:.2e}, max {max:.2e}",
                        layout.name()
                    );
                    assert!(
                        mean < 1e-4 && max < 2e-3,
                        "{name} K={k} {}: mean |dAO| {mean}, max {max} against the bytes layout",
                        layout.name()
                    );
                }
            }
            // The stored voxels, decoded from each layout, are the same.
            let st = settings(&s, 8, 4.0);
            let bits: Vec<_> = SlicemapLayout::ALL
                .into_iter()
                .map(|l| {
                    let mut r = SlicemapAo::with_options(
                        ctx,
                        &s,
                        st,
                        |_| Motion::Dynamic,
                        options(l, AoScale::Full),
                    )
                    .unwrap();
                    (r.voxelize_and_read().unwrap(), r.grid)
                })
                .collect();
            let grid = bits[0].1;
            let (w, h) = grid.raster();
            let mut filled = 0;
            for k in 0..grid.slices() {
                for j in 0..h {
                    for i in 0..w {
                        let v = bits[0].0.get(i, j, k);
                        filled += v as usize;
                        for (b, _) in &bits[1..] {
                            assert_eq!(b.get(i, j, k), v, "{name}: voxel ({i}, {j}, {k})");
                        }
                    }
                }
            }
            assert!(filled > 0, "{name} has solids");
        }
    });
}

/// At K = 4 the default layout loads at most 24 texels per shaded pixel, and every pixel's
/// instrumented count is the analytic count from its sphere centre, for every brick layout (pixels whose count changes
/// when R moves by 1e-5 of itself are ties and skipped).
#[test]
fn instrumented_load_counts_match_the_analytic_count() {
    validated(|ctx| {
        for (name, k) in [
            ("default", 4.0),
            ("room", 4.0),
            ("default", 8.0),
            ("many", 3.0),
        ] {
            let s = Scene::builtin(name).unwrap();
            for layout in SlicemapLayout::ALL
                .into_iter()
                .filter(|l| l.brick().is_some())
            {
                let st = settings(&s, 64, k);
                let mut r = SlicemapAo::with_options(
                    ctx,
                    &s,
                    st,
                    |_| Motion::Dynamic,
                    options(layout, AoScale::Full),
                )
                .unwrap();
                let (count, records) = r.count_loads(&camera_of(&s)).unwrap();
                let grid = r.grid;
                let (mut sum, mut sampled, mut ties) = (0u64, 0u64, 0);
                for rec in &records {
                    if rec[3] == 0.0 {
                        continue;
                    }
                    let loads = rec[3] as u32 - 1;
                    sum += loads as u64;
                    sampled += 1;
                    let c = [rec[0], rec[1], rec[2]];
                    let at = |radius: f32| {
                        analytic_loads(c, radius, layout, grid.raster(), grid.slices())
                    };
                    let r0 = k as f32;
                    if at(r0 * (1.0 - 1e-5)) != at(r0 * (1.0 + 1e-5)) {
                        ties += 1;
                        continue;
                    }
                    assert_eq!(
                        loads,
                        at(r0),
                        "{name} K={k} {}: centre {c:?}",
                        layout.name()
                    );
                }
                assert_eq!(
                    (sum, sampled),
                    (count.loads, count.pixels),
                    "the atomic totals"
                );
                assert!(ties * 100 <= sampled, "{ties} ties of {sampled}");
                println!(
                    "{name} K={k} {}: {:.2} loads per shaded pixel",
                    layout.name(),
                    count.per_pixel()
                );
                if k == 4.0 && layout == SlicemapLayout::default() {
                    assert!(count.per_pixel() <= 24.0, "{}", count.per_pixel());
                }
            }
        }
    });
}

/// A plate with a box on it, high over a floor: the floor is unoccluded (AO 1 at full
/// resolution), the plate is dark along the box. At half resolution the floor pixels next to
/// the plate's silhouette keep their own AO (within 0.01), where the plate pixels beside them are
/// darker: no AO bleeds across the depth edge. An open plane still reads exactly 1, at even and
/// odd sizes.
#[test]
fn half_resolution_keeps_ao_on_its_side_of_silhouettes() {
    let objects = vec![
        cuboid(
            "floor",
            DVec3::new(-6.0, -0.5, -6.0),
            DVec3::new(6.0, 0.0, 6.0),
        ),
        cuboid(
            "plate",
            DVec3::new(-1.0, 2.0, -1.0),
            DVec3::new(1.0, 2.3, 1.0),
        ),
        cuboid(
            "box",
            DVec3::new(-1.0, 2.3, -1.0),
            DVec3::new(0.0, 3.0, 1.0),
        ),
    ];
    let mut s = scene(objects, 0.5);
    s.defaults.eye = DVec3::new(1.5, 5.0, 4.0);
    s.defaults.target = DVec3::new(0.2, 1.8, 0.0);
    s.defaults.fovy_degrees = 50.0;
    let camera: Camera = camera_of(&s);
    validated(|ctx| {
        let size = 96;
        let st = settings(&s, size, 4.0);
        let layout = SlicemapLayout::default();
        let full = render(ctx, &s, st, options(layout, AoScale::Full));
        let half = render(ctx, &s, st, options(layout, AoScale::Half));
        let r = SlicemapAo::new(ctx, &s, st).unwrap();
        let rays = pixel_rays(&r, &camera);
        let tracer = Tracer::new(&s);
        // The tracer names triangles, in the scene's order: the floor's come first.
        let floor_triangles = s.objects[0].triangles.len();
        let hit: Vec<Option<usize>> = rays
            .iter()
            .map(|(o, d)| {
                tracer
                    .closest(*o, *d, 1e3)
                    .map(|h| (h.1 >= floor_triangles) as usize)
            })
            .collect();
        let n = size as usize;
        let (mut edge_floor, mut worst, mut beside) = (0, 0.0f32, Vec::new());
        for j in 1..n - 1 {
            for i in 1..n - 1 {
                let p = j * n + i;
                if hit[p] != Some(0) {
                    continue;
                }
                let others: Vec<usize> = [p - 1, p + 1, p - n, p + n]
                    .into_iter()
                    .filter(|q| hit[*q].is_some_and(|o| o != 0))
                    .collect();
                if others.is_empty() {
                    continue;
                }
                edge_floor += 1;
                assert_eq!(full[p], 1.0, "the floor is unoccluded at full resolution");
                worst = worst.max((half[p] - full[p]).abs());
                beside.extend(others.iter().map(|q| full[*q]));
            }
        }
        let beside_mean = beside.iter().sum::<f32>() / beside.len().max(1) as f32;
        println!(
            "{edge_floor} floor pixels at the silhouette: worst |half - full| {worst:.4}; the plate beside them {beside_mean:.3} on average, min {:.3}",
            beside.iter().cloned().fold(1.0, f32::min)
        );
        assert!(edge_floor > 20, "the silhouette is in view");
        assert!(worst <= 0.01, "AO bled across the silhouette: {worst}");
        assert!(
            beside.iter().any(|a| *a < 0.9),
            "the plate beside the floor is dark somewhere (else a bleed would not show)"
        );
        // Even and odd sizes: the upsample writes 4x4 pixels an invocation, the last ones
        // past the image; every pixel is written (a fresh image holds zeros on lavapipe).
        let plane = Scene::builtin("plane").unwrap();
        for (w, h) in [(64, 64), (61, 37), (2, 3)] {
            let st = Settings {
                width: w,
                height: h,
                ..settings(&plane, 64, 4.0)
            };
            let ao = render(ctx, &plane, st, options(layout, AoScale::Half));
            assert_eq!(ao.len(), (w * h) as usize);
            let worst_plane = ao.iter().cloned().fold(1.0f32, f32::min);
            assert_eq!(
                worst_plane, 1.0,
                "an open plane at half resolution, {w}x{h}"
            );
        }
    });
}
