//! The floor on a voxel face: a single grid and cascade level 0 put a face on the scene's
//! heaviest plane across the depth axis (`--lattice-planes floor`), so that the floor is
//! voxelized at its exact height and the tangent-sphere estimator reads the creases along it
//! closer to its exact value.

mod common;

use common::{camera_of, validated};
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::report::scores;
use slicemap_ao::tooling::scene::Scene;
use slicemap_ao::tooling::{Settings, SlicemapAo};
use slicemap_ao::{CascadeDesc, Estimator, Motion, SliceGrid};

const SIZE: u32 = 128;

/// The sphere estimator's MAE against its exact value on `scene`'s default view at 128 x 128,
/// K = 4, with the floor on a voxel face or the grid centred (`levels`: a forced cascade), and
/// the finest voxels' grid.
fn sphere_mae(scene: &Scene, floor: bool, levels: Option<u32>) -> (f64, SliceGrid) {
    let (ao, grid) = validated(|ctx| {
        let options = HostOptions {
            estimator: Estimator::Sphere,
            lattice_planes: floor,
            cascade: CascadeDesc {
                levels,
                ..CascadeDesc::default()
            },
            ..HostOptions::default()
        };
        let settings = Settings {
            radius: scene.defaults.radius,
            voxels_per_radius: 4.0,
            width: SIZE,
            height: SIZE,
        };
        let mut r = SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Dynamic, options)
            .expect("renderer");
        // Two frames: a cascade places its levels over what the first one saw.
        r.render(&camera_of(scene)).expect("render");
        let ao = r.render(&camera_of(scene)).expect("render").0;
        (ao, r.grid)
    });
    let s = scores(
        scene,
        &camera_of(scene),
        SIZE,
        SIZE,
        scene.defaults.radius,
        &ao,
    )
    .expect("scores");
    (s.exact.stats.expect("scored pixels").mae, grid)
}

/// Whether a voxel face of `grid` lies on `scene`'s floor.
fn face_on_floor(scene: &Scene, grid: &SliceGrid) -> bool {
    let floor = scene.lattice_planes().0[grid.depth_axis].expect("a floor");
    let k = (floor - grid.origin[grid.depth_axis]) / grid.voxel;
    (k - k.round()).abs() < 1e-6
}

/// `builtin:thin-walls` (walls on a floor): measured 0.0116 centred, 0.0042 with the floor on a
/// face (two cascade levels: 0.0114, 0.0039).
#[test]
fn the_floor_on_a_voxel_face_reads_the_creases_along_it_closer_to_the_exact_value() {
    let scene = Scene::builtin("thin-walls").unwrap();
    for levels in [None, Some(2)] {
        let (centred, centred_grid) = sphere_mae(&scene, false, levels);
        let (floor, floor_grid) = sphere_mae(&scene, true, levels);
        eprintln!("levels {levels:?}: sphere MAE centred {centred:.5}, floor on a face {floor:.5}");
        assert!(
            !face_on_floor(&scene, &centred_grid),
            "{levels:?}: the test needs an off-face floor"
        );
        assert!(
            face_on_floor(&scene, &floor_grid),
            "{levels:?}: {floor_grid:?}"
        );
        assert!(
            floor <= 0.5 * centred,
            "{levels:?}: floor on a face {floor} against centred {centred}"
        );
    }
}
