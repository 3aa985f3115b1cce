//! The GPU slicemap against the CPU solid voxelizer, bit for bit, on lavapipe under validation.

mod common;

use common::{compare_with_cpu, rotated, scene, validated, Comparison};
use glam::DVec3;
use slicemap_ao::tooling::scene::{cuboid, torus, uv_sphere, Object, Scene};
use std::f64::consts::PI;

fn compare(scene: &Scene, radius: f64) -> Comparison {
    validated(|ctx| compare_with_cpu(ctx, scene, radius))
}

/// Bit-exact outside the voxels the CPU marks as within rounding of a surface or an edge, few
/// of those, and a filled volume close to the solid's true volume (so that the reference itself
/// is not wrong in the same way as the GPU).
fn check(name: &str, scene: &Scene, radius: f64, volume: f64, volume_tolerance: f64) -> Comparison {
    let c = compare(scene, radius);
    eprintln!(
        "{name}: filled {} ambiguous {} mismatches {}",
        c.filled, c.ambiguous, c.mismatches
    );
    assert_eq!(
        c.mismatches, 0,
        "{name}: {} voxels differ from the CPU voxelizer",
        c.mismatches
    );
    assert!(c.filled > 100, "{name}: only {} voxels filled", c.filled);
    assert!(
        (c.ambiguous as f64) < 0.002 * c.filled as f64,
        "{name}: {} ambiguous voxels of {}",
        c.ambiguous,
        c.filled
    );
    let v = c.filled as f64 * c.grid.voxel.powi(3);
    assert!(
        (v - volume).abs() <= volume_tolerance * volume,
        "{name}: voxel volume {v}, solid volume {volume}"
    );
    c
}

#[test]
fn box_is_filled_exactly() {
    // Faces off slice centres: the voxelization is exactly the box's volume in voxels.
    let s = scene(
        vec![cuboid(
            "box",
            DVec3::new(0.03, 0.11, -0.07),
            DVec3::new(1.53, 0.86, 1.18),
        )],
        0.25,
    );
    check("box", &s, 0.25, 1.5 * 0.75 * 1.25, 0.05);
}

#[test]
fn rotated_box_matches_cpu() {
    let b = rotated(
        cuboid("box", DVec3::ZERO, DVec3::new(1.2, 0.7, 0.9)),
        DVec3::new(1.0, 2.0, 0.5),
        0.7,
    );
    check(
        "rotated box",
        &scene(vec![b], 0.2),
        0.2,
        1.2 * 0.7 * 0.9,
        0.05,
    );
}

#[test]
fn sphere_matches_cpu_over_three_attachments() {
    // R = 0.03 at 4 voxels per R: about 275 slices, three RGBA32UI attachments.
    let s = scene(
        vec![uv_sphere("sphere", DVec3::new(0.1, 0.2, 0.3), 1.0, 48, 24)],
        0.03,
    );
    let c = check("sphere", &s, 0.03, 4.0 / 3.0 * PI, 0.03);
    assert_eq!(c.grid.attachments(), 3);
}

#[test]
fn torus_matches_cpu() {
    let t = rotated(
        torus("torus", DVec3::ZERO, 1.0, 0.35, 48, 24),
        DVec3::X,
        0.4,
    );
    check(
        "torus",
        &scene(vec![t], 0.1),
        0.1,
        2.0 * PI * PI * 1.0 * 0.35 * 0.35,
        0.04,
    );
}

#[test]
fn boxes_touching_face_to_face_fill_both() {
    let a = cuboid(
        "a",
        DVec3::new(0.01, 0.02, 0.03),
        DVec3::new(1.01, 1.02, 1.03),
    );
    let b = cuboid(
        "b",
        DVec3::new(1.01, 0.02, 0.03),
        DVec3::new(2.01, 0.72, 1.03),
    );
    check("touching", &scene(vec![a, b], 0.2), 0.2, 1.0 + 0.7, 0.05);
}

#[test]
fn interpenetrating_solids_give_their_union() {
    // Plain XOR would empty the overlaps; the overlap layers must give the union.
    let floor = cuboid(
        "floor",
        DVec3::new(-2.0, -0.52, -2.0),
        DVec3::new(2.0, 0.03, 2.0),
    );
    let pillar = cuboid(
        "pillar",
        DVec3::new(-0.31, -0.33, -0.29),
        DVec3::new(0.33, 1.5, 0.27),
    );
    let beam = cuboid(
        "beam",
        DVec3::new(-1.03, 0.61, -0.21),
        DVec3::new(1.07, 0.93, 0.17),
    );
    let s = scene(vec![floor, pillar, beam], 0.2);
    assert_eq!(s.overlap_layers(), vec![0, 1, 0]);
    let floor_v = 4.0 * 0.55 * 4.0;
    let pillar_v = 0.64 * (1.5 - 0.03) * 0.56; // the part above the floor
    let beam_v = 2.1 * 0.32 * 0.38 - 0.64 * 0.32 * 0.38; // the part outside the pillar
    check("union", &s, 0.2, floor_v + pillar_v + beam_v, 0.05);
}

#[test]
fn duplicated_object_does_not_cancel() {
    // Exporters duplicate geometry; XOR alone would cancel it to nothing.
    let a = cuboid(
        "a",
        DVec3::new(0.01, 0.02, 0.03),
        DVec3::new(1.01, 1.02, 1.03),
    );
    let s = scene(
        vec![
            a.clone(),
            Object {
                name: "copy".into(),
                ..a
            },
        ],
        0.2,
    );
    check("duplicate", &s, 0.2, 1.0, 0.05);
}

#[test]
fn disjoint_objects_share_one_layer() {
    let a = cuboid("a", DVec3::ZERO, DVec3::ONE);
    let b = cuboid("b", DVec3::new(2.0, 0.0, 0.0), DVec3::new(3.0, 1.0, 1.0));
    let s = scene(vec![a, b], 0.2);
    assert_eq!(s.overlap_layers(), vec![0, 0]);
}
