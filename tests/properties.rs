//! Property tests: the grid fitting on random boxes, and the GPU voxelizer against the CPU
//! voxelizer on random closed meshes (boxes and spheres under random transforms, overlapping
//! or not) and random open surfaces, on lavapipe under validation.
//!
//! The GPU cases are few (lavapipe); `PROPTEST_CASES=N` runs N of each instead. The runs are
//! seeded, so that a failure reproduces.

mod common;

use common::{compare_with_cpu, rotated, scene, validated};
use glam::DVec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use slicemap_ao::tooling::scene::{cuboid, uv_sphere, Object};
use slicemap_ao::Aabb;
use slicemap_ao::Error;
use slicemap_ao::{GridLimits, SliceGrid, MAX_SLICES};

fn vec3(range: std::ops::Range<f64>) -> impl Strategy<Value = DVec3> {
    (range.clone(), range.clone(), range).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

/// Positions up to 1e5 from the origin, extents from 0 to 100 (flat boxes included), radii over
/// four decades.
fn grid_case() -> impl Strategy<Value = (Aabb, f64, f64)> {
    (
        vec3(-1.0..1.0),
        prop_oneof![Just(0.0), Just(1.0), Just(1e3), Just(1e5)],
        vec3(0.0..1.0),
        prop_oneof![Just(0.0), Just(1.0), Just(10.0), Just(100.0)],
        -3.0f64..1.0,
        1.0f64..16.0,
    )
        .prop_map(|(p, scale, e, extent_scale, log_r, k)| {
            let min = p * scale;
            let max = min + e * extent_scale;
            (Aabb { min, max }, 10f64.powf(log_r), k)
        })
}

proptest! {
    #![proptest_config(Config { cases: 512, failure_persistence: None, ..Config::default() })]

    #[test]
    fn grid_fits_encloses_and_is_minimal((b, r, k) in grid_case()) {
        let limits = GridLimits { max_raster: 4096 };
        match SliceGrid::fit(&b, r, k, limits) {
            Ok(g) => {
                prop_assert_eq!(g.voxel, r / k);
                // Rounding of far positions: |position| * a few ulps.
                let slack = b.max.abs().max(b.min.abs()).max_element() * 1e-14;
                let end = g.origin + DVec3::from(g.dims.map(|d| d as f64)) * g.voxel;
                for a in 0..3 {
                    let need = b.max[a] - b.min[a] + 2.0 * r;
                    let have = g.dims[a] as f64 * g.voxel;
                    // Encloses the padded box (short by at most the count snap, 1e-4 voxel)...
                    prop_assert!(g.origin[a] <= b.min[a] - r + 1e-4 * g.voxel + slack);
                    prop_assert!(end[a] >= b.max[a] + r - 1e-4 * g.voxel - slack);
                    // ... with less than one voxel to spare, centred on the box.
                    prop_assert!(have - g.voxel < need, "axis {} has a voxel to spare", a);
                    let centre = 0.5 * (g.origin[a] + end[a]);
                    prop_assert!((centre - b.centre()[a]).abs() <= 1e-9 * g.voxel + slack);
                }
                prop_assert!(g.slices() <= MAX_SLICES);
                prop_assert_eq!(g.slices(), *g.dims.iter().min().unwrap());
                let (w, h) = g.raster();
                prop_assert!(w.max(h) <= limits.max_raster);
                // The same box moved far away gets the same grid, moved.
                let d = DVec3::new(1e5, -7e4, 3e4);
                let moved = SliceGrid::fit(&Aabb { min: b.min + d, max: b.max + d }, r, k, limits);
                let moved = moved.expect("the moved box fits too");
                prop_assert_eq!(moved.dims, g.dims);
                prop_assert_eq!(moved.depth_axis, g.depth_axis);
                let shift = (moved.origin - g.origin - d).abs().max_element();
                prop_assert!(shift <= 1e-9 + slack * 10.0, "origin moved by {} more", shift);
            }
            Err(Error::Grid(message)) => {
                // Too many slices everywhere or too large a raster; the suggested radius fits.
                let suggested: f64 = message.rsplit(' ').next().unwrap().parse().unwrap();
                prop_assert!(suggested > r, "{}", message);
                prop_assert!(SliceGrid::fit(&b, suggested, k, limits).is_ok(), "{}", message);
            }
            Err(e) => prop_assert!(false, "unexpected error {}", e),
        }
    }
}

/// Runs `test` on `cases` values of `strategy` (seeded), all on one validated context.
fn run_on_gpu<S: Strategy>(
    cases: u32,
    strategy: S,
    test: impl Fn(&std::sync::Arc<slicemap_ao::Context>, S::Value) -> Result<(), TestCaseError>,
) {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 32,
        ..Config::default()
    };
    validated(|ctx| {
        let mut runner =
            TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha));
        if let Err(e) = runner.run(&strategy, |v| test(ctx, v)) {
            panic!("{e}");
        }
    })
}

/// A box or a sphere, sized 0.2 to 1.5, rotated about a random axis, within 1 of the origin.
/// Shrinking drives values to the ends of their ranges; the offsets keep the shrunk cases off
/// the symmetric placements (a sphere centred on a voxel corner) where most voxels are ties.
fn solid() -> impl Strategy<Value = Object> {
    (
        any::<bool>(),
        vec3(0.2..1.5),
        vec3(-1.0..1.0),
        vec3(-1.0..1.0),
        0.1f64..std::f64::consts::PI,
    )
        .prop_map(|(is_box, size, centre, axis, angle)| {
            let centre = centre + DVec3::new(0.0137, 0.0291, 0.0073);
            let o = if is_box {
                cuboid("box", centre - size * 0.5, centre + size * 0.5)
            } else {
                uv_sphere("sphere", centre, size.x * 0.5, 16, 8)
            };
            rotated(o, axis + DVec3::new(0.0, 0.0, 1e-3), angle)
        })
}

/// Bit-exact outside the CPU's ambiguous voxels, with few of those.
fn check(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    objects: Vec<Object>,
    r: f64,
) -> Result<(), TestCaseError> {
    let s = scene(objects, r);
    let c = compare_with_cpu(ctx, &s, r);
    prop_assert_eq!(c.mismatches, 0, "GPU and CPU differ");
    prop_assert!(c.filled > 0);
    prop_assert!(
        c.ambiguous * 10 <= c.filled,
        "{} ambiguous voxels of {}",
        c.ambiguous,
        c.filled
    );
    Ok(())
}

#[test]
fn gpu_voxelizer_matches_cpu_on_random_solids() {
    let case = (prop::collection::vec(solid(), 1..4), 0.1f64..0.3);
    run_on_gpu(24, case, |ctx, (objects, r)| {
        prop_assert!(objects.iter().all(Object::is_closed));
        check(ctx, objects, r)
    });
}

#[test]
fn gpu_voxelizer_matches_cpu_on_random_open_surfaces() {
    // Triangle soups: up to 8 random triangles within a unit-and-a-half box, some of them
    // steep or nearly edge-on; with a random solid beside them, as in real scenes.
    let triangle = (vec3(-0.8..0.8), vec3(-0.8..0.8), vec3(-0.8..0.8));
    let soup = prop::collection::vec(triangle, 1..8).prop_map(|ts| Object {
        name: "soup".into(),
        positions: ts.iter().flat_map(|(a, b, c)| [*a, *b, *c]).collect(),
        normals: None,
        triangles: (0..ts.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
    });
    run_on_gpu(24, (soup, solid(), 0.1f64..0.3), |ctx, (soup, solid, r)| {
        prop_assert!(!soup.is_closed());
        check(ctx, vec![soup, solid], r)
    });
}
