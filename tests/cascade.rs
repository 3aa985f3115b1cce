//! Cascades: the cascaded result against the single grid, scrolling against
//! voxelizing from scratch, continuity across a level border, and the budget's error.

mod common;

use ash::vk;
use common::rig::{module_desc, Rig};
use common::{open_quad, scene, validated};
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::gpu::Buffer;
use slicemap_ao::tooling::host::HostOptions;
use slicemap_ao::tooling::scene::{cuboid, Scene};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::AoScale;
use slicemap_ao::CascadeDesc;
use slicemap_ao::{AoModule, Error, ModuleDesc, Motion};

/// A cascade forced onto a scene one grid holds: level 0 covers all of it, so every pixel is
/// level 0's, and level 0 is the single grid's lattice: the same AO.
#[test]
fn a_cascade_equals_the_single_grid_inside_level_0() {
    let scene = Scene::builtin("default").unwrap();
    let single = module_desc(&scene, 64, 64, 1);
    let cascaded = ModuleDesc {
        cascade: CascadeDesc {
            levels: Some(2),
            ..Default::default()
        },
        ..single
    };
    let (a, b, levels) = validated(|ctx| {
        let a = Rig::new(ctx, &scene, &single).frame(0);
        let mut rig = Rig::new(ctx, &scene, &cascaded);
        let b = rig.frame(0);
        (a, b, rig.module.level_grids())
    });
    assert_eq!(levels.len(), 2);
    assert_eq!(levels[0].voxel * 2.0, levels[1].voxel);
    let worst = common::rig::max_diff(&a, &b);
    // The same voxels; the sphere centres differ by the f32 rounding of another origin.
    assert!(
        worst <= 2e-3,
        "cascaded AO differs from the single grid's by {worst}"
    );
    assert!(a.iter().any(|v| *v < 0.9), "the scene shows occlusion");
}

/// Boxes that overlap (the OR merge), an open quad (the surface voxelizer) and a thin plate
/// (the thickened mid-surface), spread over 30 units so that a small budget makes levels
/// scroll.
fn spread_scene() -> Scene {
    let mut objects = vec![cuboid(
        "ground",
        DVec3::new(-15.0, -1.0, -15.0),
        DVec3::new(15.0, 0.0, 15.0),
    )];
    for i in 0..6 {
        let x = -12.0 + 4.3 * i as f64;
        objects.push(cuboid(
            &format!("block {i}"),
            DVec3::new(x, -0.3, -2.0 + 0.7 * i as f64),
            DVec3::new(x + 1.6, 1.0 + 0.3 * i as f64, -0.4 + 0.7 * i as f64),
        ));
        // Overlapping the block: a second overlap layer.
        objects.push(cuboid(
            &format!("post {i}"),
            DVec3::new(x + 1.0, -0.5, -1.0 + 0.7 * i as f64),
            DVec3::new(x + 2.1, 2.0, 0.1 + 0.7 * i as f64),
        ));
    }
    objects.push(open_quad(
        "awning",
        [
            DVec3::new(-3.0, 1.5, 3.0),
            DVec3::new(4.0, 1.5, 3.0),
            DVec3::new(4.0, 1.9, 5.0),
            DVec3::new(-3.0, 1.9, 5.0),
        ],
    ));
    objects.push(cuboid(
        "plate",
        DVec3::new(6.0, 0.5, 4.0),
        DVec3::new(9.0, 0.53, 7.0),
    ));
    scene(objects, 0.5)
}

/// Two small levels, placed from the camera alone: these tests compare a module that scrolled
/// with a fresh one at the same camera, which a placement from what earlier frames saw would
/// not share (tests/aerial.rs covers that placement).
fn small_cascade(scene: &Scene) -> ModuleDesc {
    ModuleDesc {
        cascade: CascadeDesc {
            budget_bytes: 1 << 20,
            levels: Some(2),
            follow_view: false,
        },
        ..module_desc(scene, 32, 32, 1)
    }
}

/// The standalone host at 32 x 32 over `scene`'s small cascade, objects moving as `motion`
/// says, with `options` (its cascade replaced by the small one).
fn standalone(
    ctx: &std::sync::Arc<slicemap_ao::Context>,
    scene: &Scene,
    motion: impl Fn(usize) -> Motion,
    options: HostOptions,
) -> SlicemapAo {
    let settings = Settings {
        radius: 0.5,
        voxels_per_radius: 4.0,
        width: 32,
        height: 32,
    };
    let options = HostOptions {
        cascade: small_cascade(scene).cascade,
        ..options
    };
    let r = SlicemapAo::with_options(ctx, scene, settings, motion, options).unwrap();
    assert!(r.module().cascade().scrolls());
    r
}

/// The walked module's last frame equals the fresh module's exactly, and shows occlusion.
fn assert_same_as_fresh(walked: &[f32], fresh: &[f32]) {
    let worst = common::rig::max_diff(walked, fresh);
    assert!(worst == 0.0, "the walked module's AO differs by {worst}");
    assert!(walked.iter().any(|v| *v < 0.9), "the view shows occlusion");
}

/// A 60 degree perspective camera from `eye` to `target`, y up.
fn looking(eye: DVec3, target: DVec3) -> Camera {
    Camera {
        eye,
        target,
        up: DVec3::Y,
        fovy_degrees: 60.0,
        ortho_height: None,
    }
}

fn moved(camera: &Camera, offset: DVec3) -> Camera {
    Camera {
        eye: camera.eye + offset,
        target: camera.target + offset,
        ..*camera
    }
}

/// Every level's slicemap storage, read back.
fn read_levels(rig: &mut Rig) -> Vec<Vec<u8>> {
    let desc = *rig.module.desc();
    let cascade = rig.module.cascade().clone();
    (0..cascade.levels())
        .map(|l| {
            let bytes = desc.layout.bytes(&cascade.level_shape(l));
            let usage = vk::BufferUsageFlags::TRANSFER_DST;
            let buffer =
                Buffer::new(&rig.ctx, "level", bytes, usage, MemoryLocation::GpuToCpu).unwrap();
            let cmd = rig.submit.begin().unwrap();
            // SAFETY: `cmd` was just begun and the last frame waited for; the buffer lives
            // until after the wait.
            unsafe {
                rig.module.begin_frame(cmd, 0).unwrap();
                rig.module
                    .record_level_slicemap_readback(
                        cmd,
                        l as usize,
                        buffer.handle(),
                        0,
                        buffer.size(),
                    )
                    .unwrap();
            }
            rig.submit.submit_and_wait().unwrap();
            rig.module.frame_submitted(0).unwrap();
            buffer.mapped().unwrap().to_vec()
        })
        .collect()
}

/// The static slabs scrolled by a move and topped up with the uncovered band hold exactly
/// what voxelizing the moved levels from scratch gives.
#[test]
fn a_scrolled_level_is_bit_identical_to_one_voxelized_from_scratch() {
    let scene = spread_scene();
    let desc = small_cascade(&scene);
    let start = looking(DVec3::new(-4.0, 6.0, -6.0), DVec3::new(-4.0, 0.0, 0.0));
    // Along u and v both, by a few voxels and by more than a step, at either level.
    let offsets = [
        DVec3::new(1.3, 0.0, 0.45),
        DVec3::new(3.1, 0.0, -2.2),
        DVec3::new(-0.7, 0.0, 5.0),
    ];
    let (scrolled, fresh, moves) = validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &desc);
        assert!(
            rig.module.cascade().scrolls(),
            "the budget forces scrolling"
        );
        rig.camera = start;
        rig.frame(0);
        let mut moves = 0;
        let mut before = rig.module.level_grids();
        let mut at = start;
        for o in offsets {
            at = moved(&at, o);
            rig.camera = at;
            rig.frame(0);
            let now = rig.module.level_grids();
            moves += now.iter().zip(&before).filter(|(a, b)| a != b).count();
            before = now;
        }
        assert!(rig.module.static_cache_current());
        let scrolled = read_levels(&mut rig);
        let mut again = Rig::new(ctx, &scene, &desc);
        again.camera = at;
        again.frame(0);
        assert_eq!(again.module.level_grids(), rig.module.level_grids());
        (scrolled, read_levels(&mut again), moves)
    });
    assert!(moves >= 3, "the levels moved {moves} times");
    for (l, (a, b)) in scrolled.iter().zip(&fresh).enumerate() {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "level {l}: {differing} bytes differ");
        assert!(a.iter().any(|x| *x != 0), "level {l} holds voxels");
    }
}

/// Static objects moved, removed and added while the levels scroll: each level's static slabs
/// are topped up with the uncovered band and the changed objects' columns only, and hold
/// exactly what voxelizing the final scene from scratch gives.
#[test]
fn static_changes_while_the_levels_scroll_are_bit_identical_to_voxelizing_from_scratch() {
    let scene = spread_scene();
    let desc = small_cascade(&scene);
    let start = looking(DVec3::new(-4.0, 6.0, -6.0), DVec3::new(-4.0, 0.0, 0.0));
    let offsets = [
        DVec3::new(1.3, 0.0, 0.45),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(3.1, 0.0, -2.2),
    ];
    // Object 1 again, static, at a place that moves each frame.
    let extra = |rig: &Rig, step: usize| {
        let mut d = rig
            .geometry
            .object_desc(1, Motion::Static, rig.module.grid());
        d.world_from_object =
            glam::DMat4::from_translation(DVec3::new(0.4 * step as f64, 0.0, -0.3))
                * rig.transforms[1];
        d
    };
    let (changed, fresh) = validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &desc);
        rig.camera = start;
        rig.frame(0);
        // SAFETY: the rig's geometry outlives its module (field order).
        let mut id = unsafe { rig.module.add_object(extra(&rig, 0)).unwrap() };
        let mut at = start;
        for (step, o) in offsets.into_iter().enumerate() {
            at = moved(&at, o);
            rig.camera = at;
            rig.module.remove_object(id).unwrap();
            // SAFETY: as above.
            id = unsafe { rig.module.add_object(extra(&rig, step + 1)).unwrap() };
            let d = extra(&rig, step + 2);
            rig.module.set_transform(id, d.world_from_object).unwrap();
            rig.frame(0);
        }
        assert!(rig.module.static_cache_current());
        let changed = read_levels(&mut rig);
        let mut again = Rig::new(ctx, &scene, &desc);
        // SAFETY: as above.
        unsafe {
            again
                .module
                .add_object(extra(&again, offsets.len() + 1))
                .unwrap()
        };
        again.camera = at;
        again.frame(0);
        assert_eq!(again.module.level_grids(), rig.module.level_grids());
        (changed, read_levels(&mut again))
    });
    for (l, (a, b)) in changed.iter().zip(&fresh).enumerate() {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "level {l}: {differing} bytes differ");
    }
}

/// A wall along x seen from above crosses level 0's border and level 1's outer border: the
/// darkest pixel of each image column (the crease at the wall's foot) changes from column to
/// column by no more than the single grid's own variation plus the blend's bound, the column
/// step over the narrowest band. A hard switch between levels (or to "unoccluded" past the
/// last level) jumps by the levels' AO difference instead.
#[test]
fn ao_is_continuous_across_level_borders() {
    let scene = scene(
        vec![
            cuboid(
                "ground",
                DVec3::new(-20.0, -1.0, -4.0),
                DVec3::new(20.0, 0.0, 4.0),
            ),
            cuboid(
                "wall",
                DVec3::new(-20.0, 0.0, 0.0),
                DVec3::new(20.0, 2.0, 0.5),
            ),
        ],
        0.5,
    );
    let (w, h) = (256u32, 24u32);
    let camera = Camera {
        eye: DVec3::new(0.0, 14.0, -0.6),
        target: DVec3::new(0.0, 0.0, -0.6),
        up: DVec3::Z,
        fovy_degrees: 12.0,
        ortho_height: None,
    };
    let single = module_desc(&scene, w, h, 1);
    let cascaded = ModuleDesc {
        cascade: CascadeDesc {
            budget_bytes: 1 << 20,
            levels: Some(2),
            ..Default::default()
        },
        ..single
    };
    let (a, b, band_world, levels) = validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &single);
        rig.camera = camera;
        let a = rig.frame(0);
        let mut rig = Rig::new(ctx, &scene, &cascaded);
        rig.camera = camera;
        let b = rig.frame(0);
        let c = rig.module.cascade();
        let band = c.blend_band_voxels() as f64 * c.voxel(0);
        (a, b, band, rig.module.level_grids())
    });
    // The view is 14 * tan(6 deg) * 2 * aspect wide: well past level 1's window.
    let view_width = 2.0 * 14.0 * (6.0f64).to_radians().tan() * w as f64 / h as f64;
    let level1_width = levels[1].voxel * levels[1].dims[0] as f64;
    assert!(view_width > level1_width, "{view_width} {level1_width}");
    let step = view_width / w as f64;
    let darkest = |ao: &[f32]| -> Vec<f32> {
        (0..w as usize)
            .map(|i| {
                (0..h as usize)
                    .map(|j| ao[j * w as usize + i])
                    .fold(1.0, f32::min)
            })
            .collect()
    };
    let jumps = |m: &[f32]| {
        m.windows(2)
            .map(|p| (p[1] - p[0]).abs())
            .fold(0.0, f32::max)
    };
    let (ma, mb) = (darkest(&a), darkest(&b));
    let bound = jumps(&ma) as f64 + step / band_world + 0.01;
    let worst = jumps(&mb) as f64;
    assert!(
        worst <= bound,
        "a jump of {worst} between neighbouring columns, more than {bound}"
    );
    // The crease is dark at the centre and reads 1 (no level holds it) at the image's ends:
    // the blend had something to do.
    let (centre, end) = (mb[w as usize / 2], mb[0].min(mb[w as usize - 1]));
    assert!(centre < 0.8 && end > 0.99, "centre {centre}, ends {end}");
}

/// A budget too small for one level of the requested R and K names the smallest that works.
#[test]
fn a_budget_too_small_names_the_smallest_that_works() {
    let scene = spread_scene();
    let desc = ModuleDesc {
        cascade: CascadeDesc {
            budget_bytes: 4 << 10,
            levels: None,
            ..Default::default()
        },
        ..module_desc(&scene, 16, 16, 1)
    };
    validated(|ctx| match AoModule::new(ctx, &desc) {
        Err(Error::Grid(m)) => {
            assert!(m.contains("smallest budget that works is"), "{m}")
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a 4 KiB budget was accepted"),
    });
}

/// Half resolution over cascades: every level writes level 0's point, weighted like its AO, so
/// the upsample sees one point per sample; the image stays close to the full-resolution one
/// and an open plane still reads exactly 1.
#[test]
fn half_resolution_over_cascades_follows_full_resolution() {
    let scene = spread_scene();
    let full = ModuleDesc {
        width: 64,
        height: 64,
        ..small_cascade(&scene)
    };
    let half = ModuleDesc {
        ao_scale: AoScale::Half,
        ..full
    };
    let plane = common::scene(
        vec![cuboid(
            "ground",
            DVec3::new(-15.0, -1.0, -15.0),
            DVec3::new(15.0, 0.0, 15.0),
        )],
        0.5,
    );
    let camera = looking(DVec3::new(-4.0, 6.0, -6.0), DVec3::new(-4.0, 0.0, 0.0));
    let (a, b, flat) = validated(|ctx| {
        let frame = |scene: &Scene, desc: &ModuleDesc| {
            let mut rig = Rig::new(ctx, scene, desc);
            assert!(rig.module.cascade().scrolls());
            rig.camera = camera;
            rig.frame(0)
        };
        let a = frame(&scene, &full);
        let b = frame(&scene, &half);
        let flat = frame(
            &plane,
            &ModuleDesc {
                bounds: plane.bounds(),
                ..half
            },
        );
        (a, b, flat)
    });
    let mean = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
    assert!(mean < 0.02, "half resolution differs by {mean} on average");
    assert!(a.iter().any(|v| *v < 0.8), "the scene shows occlusion");
    let darkest = flat.iter().cloned().fold(1.0, f32::min);
    assert_eq!(darkest, 1.0, "an open plane reads {darkest}");
}

/// The load counter over cascades: every level's loads, each pixel counted once; a coarser
/// level reads fewer, so the mean stays within the single grid's bound.
#[test]
fn the_load_counter_counts_every_level() {
    let scene = spread_scene();
    let loads = validated(|ctx| {
        if !ctx.enabled_features().fragment_stores_and_atomics {
            return None;
        }
        let options = HostOptions {
            count_loads: true,
            ..Default::default()
        };
        let mut r = standalone(ctx, &scene, |_| Motion::Static, options);
        let camera = scene.defaults.camera();
        r.render(&camera).unwrap();
        Some(r.count_loads(&camera).unwrap().0)
    });
    if let Some(l) = loads {
        assert!(l.pixels > 0);
        let per_pixel = l.per_pixel();
        assert!(
            (1.0..=24.0).contains(&per_pixel),
            "{per_pixel} loads per pixel"
        );
    }
}

/// Bent normals over cascades: on an open plane every level's bent normal is the plane's
/// normal, and so is their blend.
#[test]
fn bent_normals_over_cascades_are_the_normal_on_an_open_plane() {
    let plane = common::scene(
        vec![cuboid(
            "ground",
            DVec3::new(-15.0, -1.0, -15.0),
            DVec3::new(15.0, 0.0, 15.0),
        )],
        0.5,
    );
    let bent = validated(|ctx| {
        let options = HostOptions {
            bent_normal_format: Some(vk::Format::R32G32B32A32_SFLOAT),
            ..Default::default()
        };
        let mut r = standalone(ctx, &plane, |_| Motion::Static, options);
        let camera = looking(DVec3::new(-4.0, 3.0, -6.0), DVec3::new(0.0, 0.0, 4.0));
        r.render(&camera).unwrap();
        r.read_bent_normals().unwrap()
    });
    let seen: Vec<&[f32; 3]> = bent.iter().filter(|b| b[1] != 0.0).collect();
    assert!(seen.len() > 100, "{} pixels see the plane", seen.len());
    for b in seen {
        assert!(
            b[0].abs() < 1e-3 && (b[1] - 1.0).abs() < 1e-3 && b[2].abs() < 1e-3,
            "{b:?}"
        );
    }
}

/// Two frame slots, the camera walking: each slot's slicemap catches up with the static slabs
/// its own way (its band since its last repack), under synchronization validation; the last
/// frame's AO equals that of a module that starts at the last camera.
#[test]
fn two_slots_scrolling_agree_with_a_fresh_module() {
    let scene = spread_scene();
    let desc = ModuleDesc {
        frames_in_flight: 2,
        ..small_cascade(&scene)
    };
    let start = looking(DVec3::new(-6.0, 4.0, -6.0), DVec3::new(-6.0, 0.0, 2.0));
    let (walked, fresh) = validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &desc);
        let mut at = start;
        let mut last = Vec::new();
        for f in 0..9 {
            at = moved(&at, DVec3::new(0.9, 0.0, 0.35));
            rig.camera = at;
            last = rig.frame(f % 2);
        }
        let mut again = Rig::new(ctx, &scene, &desc);
        again.camera = at;
        let fresh = again.frame(0);
        (last, fresh)
    });
    assert_same_as_fresh(&walked, &fresh);
}

/// A dynamic object moving while the camera walks: voxelized into every level it reaches each
/// frame, in union with the scrolled static slabs; the last frame equals a fresh module's.
#[test]
fn a_moving_object_over_scrolling_levels_agrees_with_a_fresh_module() {
    let scene = spread_scene();
    let moving = 2; // a post, overlapping its block: the merge runs on dynamic slabs too
    let motion = |i: usize| {
        if i == moving {
            Motion::Dynamic
        } else {
            Motion::Static
        }
    };
    let start = looking(DVec3::new(-9.0, 4.0, -7.0), DVec3::new(-9.0, 0.0, 0.0));
    let (walked, fresh) = validated(|ctx| {
        let mut r = standalone(ctx, &scene, motion, HostOptions::default());
        let mut at = start;
        let mut offset = DVec3::ZERO;
        let mut last = Vec::new();
        for _ in 0..6 {
            at = moved(&at, DVec3::new(1.1, 0.0, 0.2));
            offset += DVec3::new(0.7, 0.0, 0.1);
            r.move_object(moving, offset).unwrap();
            last = r.render(&at).unwrap().0;
        }
        let mut again = standalone(ctx, &scene, motion, HostOptions::default());
        again.move_object(moving, offset).unwrap();
        let fresh = again.render(&at).unwrap().0;
        (last, fresh)
    });
    assert_same_as_fresh(&walked, &fresh);
}

/// Resizing and changing R keep a cascaded module working (the levels rebuilt with R).
#[test]
fn a_cascaded_module_resizes_and_changes_its_radius() {
    let scene = spread_scene();
    let desc = small_cascade(&scene);
    validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &desc);
        rig.frame(0);
        rig.module.resize(24, 24).unwrap();
        rig.gbuffer = Rig::gbuffer(ctx, rig.module.desc());
        rig.readback = Rig::readback(ctx, rig.module.desc());
        let a = rig.frame(0);
        assert_eq!(a.len(), 24 * 24);
        rig.module.set_radius(0.6, 4.0).unwrap();
        assert!(rig.module.cascade().scrolls());
        assert_eq!(rig.module.cascade().voxel(0), 0.15);
        let b = rig.frame(0);
        assert!(b.iter().all(|v| (0.0..=1.0).contains(v)));
        assert_ne!(a, b, "R changed the AO");
    });
}

/// A singular projection is refused before the cascade AO's rendering begins: the same command
/// buffer then records a good AO and submits cleanly under validation.
#[test]
fn a_singular_projection_leaves_the_cascade_frame_recordable() {
    let scene = spread_scene();
    let desc = small_cascade(&scene);
    validated(|ctx| {
        let mut rig = Rig::new(ctx, &scene, &desc);
        assert!(rig.module.cascade().scrolls());
        let cmd = rig.submit.begin().unwrap();
        let mut gbuffer = Rig::gbuffer(ctx, &desc);
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.inputs(cmd, &mut gbuffer, &rig.camera.clone()) };
        let singular = slicemap_ao::AoInputs {
            projection: glam::DMat4::ZERO,
            ..inputs
        };
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait below.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            assert!(rig.module.record_ao(cmd, 0, &singular, None).is_err());
            rig.module.record_ao(cmd, 0, &inputs, None).unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}
