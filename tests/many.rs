//! Ten thousand objects, a thousand of them moved by the host: the GPU slicemap against the CPU
//! voxelizer over the whole grid, under synchronization validation.

mod common;

use common::{compare_renderer_with_cpu, validated};
use glam::DVec3;
use slicemap_ao::tooling::host::{HostOptions, Settings, SlicemapAo};
use slicemap_ao::tooling::scene::{many_boxes, Scene};
use slicemap_ao::Motion;

/// `builtin:many10k`'s floor and boxes, every tenth box moved by `offset`.
fn boxes(offset: DVec3) -> Scene {
    Scene::new(many_boxes(100, |k| {
        if k % 10 == 0 {
            offset
        } else {
            DVec3::ZERO
        }
    }))
    .unwrap()
}

#[test]
fn ten_thousand_objects_a_thousand_moved_voxelize_as_the_cpu_does() {
    let rest = boxes(DVec3::ZERO);
    assert_eq!(rest.objects.len(), 10_001);
    let builtin = Scene::builtin("many10k").unwrap();
    assert_eq!(builtin.objects.len(), rest.objects.len());
    let offset = DVec3::new(0.31, 0.0, -0.17);
    let moved_scene = boxes(offset);
    let comparison = validated(|ctx| {
        let settings = Settings {
            radius: 0.5,
            voxels_per_radius: 4.0,
            width: 8,
            height: 8,
        };
        // Every tenth box (object 1 + 10 k) moves; the floor and the rest are cached.
        let movers = |i: usize| i >= 1 && (i - 1) % 10 == 0;
        let motion = |i: usize| {
            if movers(i) {
                Motion::Dynamic
            } else {
                Motion::Static
            }
        };
        let mut r =
            SlicemapAo::with_options(ctx, &rest, settings, motion, HostOptions::default()).unwrap();
        r.voxelize_and_read().unwrap();
        for i in (1..rest.objects.len()).filter(|&i| movers(i)) {
            r.move_object(i, offset).unwrap();
        }
        compare_renderer_with_cpu(&mut r, &moved_scene)
    });
    println!(
        "10,001 objects: filled {} ambiguous {} mismatches {}",
        comparison.filled, comparison.ambiguous, comparison.mismatches
    );
    assert_eq!(comparison.mismatches, 0);
    // The floor and every box: 102^2 x 0.5 and 10,000 x 0.5 x 0.5 x 0.6 of volume.
    let volume = comparison.filled as f64 * comparison.grid.voxel.powi(3);
    let expected = 102.0 * 102.0 * 0.5 + 10_000.0 * 0.15;
    assert!(
        (volume - expected).abs() < 0.05 * expected,
        "voxel volume {volume}, solids {expected}"
    );
}
