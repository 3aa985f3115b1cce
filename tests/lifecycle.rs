//! The module's frame lifecycle as an engine drives it, each case checked against a fresh
//! module's output under synchronization validation: a frame recorded and thrown away, a
//! resize, an R change, G-buffer views destroyed and recreated (with reused handle values where
//! the driver reuses them), two views in one slot, a module dropped after its frames completed.

mod common;

use common::rig::{max_diff, module_desc, target_writable, unorm16, Rig};
use common::validated;
use glam::DVec3;
use slicemap_ao::tooling::Scene;
use slicemap_ao::vk::barrier::Access;

fn scene() -> Scene {
    Scene::builtin("default").unwrap()
}

/// The AO a fresh module gives for `desc` with the rig's default camera.
fn fresh(
    ctx: &std::sync::Arc<slicemap_ao::vk::Context>,
    desc: &slicemap_ao::ModuleDesc,
) -> Vec<f32> {
    Rig::new(ctx, &scene(), desc).frame(0)
}

/// Some occlusion and some open sky: a frame that shows anything.
fn assert_shows_something(ao: &[f32]) {
    assert!(ao.iter().any(|a| *a < 0.95), "no occlusion anywhere");
    assert!(ao.iter().all(|a| a.is_finite() && (0.0..=1.0).contains(a)));
}

#[test]
fn a_frame_recorded_and_thrown_away_loses_nothing() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 48, 40, 2);
        let expected = fresh(ctx, &desc);
        assert_shows_something(&expected);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        // The first frame would build the static cache; it is recorded, never submitted.
        let cmd = rig.submit.begin().unwrap();
        let projection = rig.projection();
        let inputs = rig.gbuffer.record_for_ao(
            cmd,
            &rig.geometry,
            &rig.transforms,
            rig.camera.view(),
            projection,
        );
        // SAFETY: `cmd` was just begun; it is reset below without being submitted.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &inputs).unwrap();
        }
        // Swapchain out of date: the host resets its command buffer and records again.
        let ao = rig.frame(0);
        assert_eq!(max_diff(&ao, &expected), 0.0);
    });
}

#[test]
fn resize_keeps_the_objects_and_the_static_cache_and_retires_the_old_images_until_their_frames_completed(
) {
    validated(|ctx| {
        let small = module_desc(&scene(), 32, 24, 2);
        let large = module_desc(&scene(), 48, 40, 2);
        let expected = fresh(ctx, &large);
        let mut rig = Rig::new(ctx, &scene(), &small);
        rig.frame(0);
        rig.frame(1);
        assert!(rig.module.static_cache_current());
        rig.module.resize(48, 40).unwrap();
        assert!(
            rig.module.static_cache_current(),
            "resize keeps the static cache"
        );
        // Slots 0 and 1 were submitted and not yet begun again: the old images wait.
        assert_eq!(rig.module.retired_count(), 1);
        rig.gbuffer = Rig::gbuffer(ctx, &large);
        rig.readback = Rig::readback(ctx, &large);
        let ao = rig.frame(0);
        assert_eq!(rig.module.retired_count(), 1, "slot 1 may still read them");
        assert_eq!(max_diff(&ao, &expected), 0.0);
        rig.frame(1);
        assert_eq!(rig.module.retired_count(), 0, "both slots completed");
        assert!(rig.module.resize(0, 40).is_err());
        assert_eq!(rig.module.desc().width, 48, "unchanged on error");
    });
}

#[test]
fn changing_r_rebuilds_the_grid_and_keeps_the_objects() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 40, 32, 1);
        let wider = slicemap_ao::ModuleDesc {
            radius: desc.radius * 1.5,
            voxels_per_radius: 3.0,
            ..desc
        };
        let expected = fresh(ctx, &wider);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let before = rig.frame(0);
        rig.module
            .set_radius(wider.radius, wider.voxels_per_radius)
            .unwrap();
        assert!(
            !rig.module.static_cache_current(),
            "a new grid needs voxelizing"
        );
        assert_eq!(rig.module.grid().dims, {
            let m = slicemap_ao::AoModule::new(ctx, &wider).unwrap();
            m.grid().dims
        });
        let ao = rig.frame(0);
        assert_eq!(max_diff(&ao, &expected), 0.0);
        assert!(max_diff(&ao, &before) > 0.0, "R changed nothing");
    });
}

#[test]
fn recreated_gbuffer_views_are_read_afresh() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 40, 32, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        rig.frame(0);
        let old = (rig.gbuffer.depth.view(), rig.gbuffer.normal.view());
        // The host recreates its G-buffer (as on a resize to the same size) and moves the
        // camera: the new views may come back with the old handle values.
        rig.gbuffer = Rig::gbuffer(ctx, &desc);
        let new = (rig.gbuffer.depth.view(), rig.gbuffer.normal.view());
        println!("views reused: {}", old == new);
        rig.camera.eye += DVec3::new(0.7, 0.3, -0.4);
        let ao = rig.frame(0);
        let mut fresh_rig = Rig::new(ctx, &scene(), &desc);
        fresh_rig.camera = rig.camera;
        let expected = fresh_rig.frame(0);
        assert_shows_something(&expected);
        assert_eq!(max_diff(&ao, &expected), 0.0);
    });
}

#[test]
fn two_views_in_one_slot() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 40, 32, 2);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let first_camera = rig.camera;
        let mut second_camera = rig.camera;
        second_camera.eye += DVec3::new(-0.8, 0.2, 0.5);
        let expected_first = Rig::new(ctx, &scene(), &desc).frame(0);
        let expected_second = {
            let mut r = Rig::new(ctx, &scene(), &desc);
            r.camera = second_camera;
            r.frame(0)
        };
        assert!(max_diff(&expected_first, &expected_second) > 0.0);

        let mut second_gbuffer = Rig::gbuffer(ctx, &desc);
        let target = rig.target();
        let target_readback = Rig::readback(ctx, &desc);
        let cmd = rig.submit.begin().unwrap();
        let projection = rig.projection();
        let (geometry, transforms) = (&rig.geometry, &rig.transforms);
        let first =
            rig.gbuffer
                .record_for_ao(cmd, geometry, transforms, first_camera.view(), projection);
        let second = second_gbuffer.record_for_ao(
            cmd,
            geometry,
            transforms,
            second_camera.view(),
            projection,
        );
        target_writable(ctx, cmd, &target);
        // SAFETY: `cmd` was just begun; both G-buffers, the target and the readbacks live
        // until the wait below.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            rig.module
                .record_ao(cmd, 0, &first, Some(target.view()))
                .unwrap();
            rig.module.record_ao(cmd, 0, &second, None).unwrap();
            rig.module
                .record_ao_readback(cmd, 0, &rig.readback)
                .unwrap();
        }
        target.record_copy_to_buffer(cmd, Access::ColorAttachmentWrite, &target_readback);
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
        assert_eq!(max_diff(&unorm16(&target_readback), &expected_first), 0.0);
        assert_eq!(max_diff(&unorm16(&rig.readback), &expected_second), 0.0);
    });
}

#[test]
fn a_module_dropped_after_its_frames_completed_leaves_nothing_behind() {
    // `validated` fails on any message, leaks and destruction in use included.
    validated(|ctx| {
        let desc = module_desc(&scene(), 32, 32, 2);
        let expected = fresh(ctx, &desc);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let mut last = Vec::new();
        for f in 0..4 {
            last = rig.frame(f % 2);
        }
        assert_eq!(max_diff(&last, &expected), 0.0);
        // Every frame was waited for: the module goes first, then the host's buffers.
        let Rig {
            submit,
            module,
            gbuffer,
            readback,
            geometry,
            ..
        } = rig;
        drop(submit);
        drop(module);
        drop((gbuffer, readback, geometry));
    });
}

#[test]
fn pipelines_created_through_a_host_cache_give_the_same_frame() {
    // lavapipe keeps no data in pipeline caches (32 header bytes before and after), so what
    // can be checked here is that every creation through the host's cache is valid (the layer
    // checks each) and the module's output is unchanged.
    validated(|ctx| {
        let d = &ctx.device;
        let info = ash::vk::PipelineCacheCreateInfo::default();
        // SAFETY: the test context's device; destroyed below after the module.
        let cache = unsafe { d.create_pipeline_cache(&info, None) }.unwrap();
        let desc = module_desc(&scene(), 32, 24, 1);
        let expected = fresh(ctx, &desc);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        // SAFETY: the cache is the device's, alive until after the module, used by no one else.
        let cached = unsafe { slicemap_ao::AoModule::with_pipeline_cache(ctx, &desc, cache) };
        rig.module = cached.unwrap();
        for i in 0..rig.geometry.objects.len() {
            let o = rig
                .geometry
                .object_desc(i, slicemap_ao::Motion::Static, rig.module.grid());
            // SAFETY: the geometry's buffers outlive the module.
            unsafe { rig.module.add_object(o).unwrap() };
        }
        rig.module.resize(32, 24).unwrap();
        assert_eq!(max_diff(&rig.frame(0), &expected), 0.0);
        drop(rig);
        unsafe { d.destroy_pipeline_cache(cache, None) };
    });
}
