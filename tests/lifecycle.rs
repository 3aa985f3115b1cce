//! The module's frame lifecycle as an engine drives it, each case checked against a fresh
//! module's output under synchronization validation: a frame recorded and thrown away, a
//! resize, an R change, G-buffer views destroyed and recreated (with reused handle values where
//! the driver reuses them), two views in one slot, a module dropped after its frames completed.

mod common;

use ash::vk;
use common::rig::{max_diff, module_desc, target_writable, unorm16, Rig};
use common::validated;
use glam::DVec3;
use slicemap_ao::tooling::gpu::Access;
use slicemap_ao::tooling::Scene;

fn scene() -> Scene {
    Scene::builtin("default").unwrap()
}

/// The AO a fresh module gives for `desc` with the rig's default camera.
fn fresh(ctx: &std::sync::Arc<slicemap_ao::Context>, desc: &slicemap_ao::ModuleDesc) -> Vec<f32> {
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
        let (geometry, transforms) = (&rig.geometry, &rig.transforms);
        // SAFETY: `cmd` was just begun; it is reset below without being submitted.
        let inputs = unsafe {
            rig.gbuffer
                .record_for_ao(cmd, geometry, transforms, rig.camera.view(), projection)
        };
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
fn a_discarded_frame_commits_nothing_and_cannot_be_marked_submitted() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 48, 40, 2);
        let expected = fresh(ctx, &desc);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; it is reset below without being submitted.
        unsafe {
            let inputs = rig.own_inputs(cmd);
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &inputs).unwrap();
        }
        assert!(
            rig.module.discard_frame(1).is_err(),
            "no frame is open in slot 1"
        );
        rig.module.discard_frame(0).unwrap();
        assert_eq!(rig.module.open_slot(), None);
        assert!(rig.module.frame_submitted(0).is_err());
        assert!(rig.module.discard_frame(0).is_err(), "already discarded");
        assert!(
            !rig.module.static_cache_current(),
            "the discarded frame built nothing"
        );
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

/// A host's own 2D view of `image` (what an engine makes of its G-buffer images).
fn host_view(
    ctx: &slicemap_ao::Context,
    image: &slicemap_ao::tooling::gpu::Image,
) -> vk::ImageView {
    let info = vk::ImageViewCreateInfo::default()
        .image(image.handle())
        .view_type(vk::ImageViewType::TYPE_2D)
        .format(image.format())
        .subresource_range(image.range());
    // SAFETY: a view of a live image of the test's device; destroyed by the test.
    unsafe { ctx.device.create_image_view(&info, None) }.unwrap()
}

/// One frame whose AO reads the host's views `(depth, normal)` of `gbuffer` drawn from `camera`.
fn frame_with_views(
    rig: &mut Rig,
    gbuffer: &mut slicemap_ao::tooling::host::gbuffer::GBufferPass,
    camera: &slicemap_ao::tooling::Camera,
    (depth, normal): (vk::ImageView, vk::ImageView),
) -> Vec<f32> {
    let cmd = rig.submit.begin().unwrap();
    let projection = rig.projection();
    let (geometry, transforms) = (&rig.geometry, &rig.transforms);
    // SAFETY: `cmd` was just begun; the G-buffer lives until the wait below.
    let inputs =
        unsafe { gbuffer.record_for_ao(cmd, geometry, transforms, camera.view(), projection) };
    let inputs = slicemap_ao::AoInputs {
        depth,
        normal,
        ..inputs
    };
    // SAFETY: `cmd` was just begun; the views live until the wait below.
    unsafe {
        rig.module.begin_frame(cmd, 0).unwrap();
        rig.module.record_frame(cmd, 0, &inputs).unwrap();
        rig.module
            .record_ao_readback(cmd, 0, rig.readback.handle(), 0, rig.readback.size())
            .unwrap();
    }
    rig.submit.submit_and_wait().unwrap();
    rig.module.frame_submitted(0).unwrap();
    unorm16(&rig.readback)
}

/// The host destroys its G-buffer views and makes new ones of other images (drawn from a moved
/// camera): the frame must equal a fresh module's. Returns whether the new views came back with
/// the old handle values (in any order).
fn recreated_views_case(ctx: &std::sync::Arc<slicemap_ao::Context>) -> bool {
    let desc = module_desc(&scene(), 40, 32, 1);
    let mut rig = Rig::new(ctx, &scene(), &desc);
    let first_camera = rig.camera;
    let mut second_camera = rig.camera;
    second_camera.eye += DVec3::new(0.7, 0.3, -0.4);
    let mut first = Rig::gbuffer(ctx, &desc);
    let mut second = Rig::gbuffer(ctx, &desc);
    let old = (host_view(ctx, &first.depth), host_view(ctx, &first.normal));
    frame_with_views(&mut rig, &mut first, &first_camera, old);
    // SAFETY: the frame that used them was waited for.
    unsafe {
        ctx.device.destroy_image_view(old.0, None);
        ctx.device.destroy_image_view(old.1, None);
    }
    let new = (
        host_view(ctx, &second.depth),
        host_view(ctx, &second.normal),
    );
    let reused = [new.0, new.1].iter().all(|v| *v == old.0 || *v == old.1);
    let ao = frame_with_views(&mut rig, &mut second, &second_camera, new);
    // SAFETY: waited for.
    unsafe {
        ctx.device.destroy_image_view(new.0, None);
        ctx.device.destroy_image_view(new.1, None);
    }
    let mut fresh_rig = Rig::new(ctx, &scene(), &desc);
    fresh_rig.camera = second_camera;
    let expected = fresh_rig.frame(0);
    assert_shows_something(&expected);
    assert_eq!(max_diff(&ao, &expected), 0.0);
    drop((first, second));
    reused
}

#[test]
fn recreated_gbuffer_views_are_read_afresh() {
    // The validation layer wraps handles in unique ids, so no value comes back here; the
    // unvalidated case below is where lavapipe reuses them.
    let reused = validated(recreated_views_case);
    println!("handle values reused under validation: {reused}");
}

#[test]
fn recreated_gbuffer_views_with_reused_handle_values_are_read_afresh() {
    let ctx = slicemap_ao::Context::new(&Default::default()).unwrap();
    let reused = recreated_views_case(&ctx);
    println!("handle values reused without the layer: {reused}");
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
        // SAFETY: `cmd` was just begun; both G-buffers live until the wait below.
        let (first, second) = unsafe {
            let first_view = first_camera.view();
            let second_view = second_camera.view();
            (
                rig.gbuffer
                    .record_for_ao(cmd, geometry, transforms, first_view, projection),
                second_gbuffer.record_for_ao(cmd, geometry, transforms, second_view, projection),
            )
        };
        // SAFETY: `cmd` was just begun; both G-buffers, the target and the readbacks live
        // until the wait below.
        unsafe {
            target_writable(ctx, cmd, &target);
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            rig.module
                .record_ao(cmd, 0, &first, Some(&target.ao_target()))
                .unwrap();
            rig.module.record_ao(cmd, 0, &second, None).unwrap();
            rig.module
                .record_ao_readback(cmd, 0, rig.readback.handle(), 0, rig.readback.size())
                .unwrap();
            let (b, prev) = (target_readback.handle(), Access::ColorAttachmentWrite);
            target.record_copy_to_buffer(cmd, prev, b, 0);
        }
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

#[test]
fn the_module_can_move_to_and_be_shared_with_other_threads() {
    // No Cell and no raw pointer in the module: an engine may record from a worker thread.
    fn send_and_sync<T: Send + Sync>() {}
    send_and_sync::<slicemap_ao::AoModule>();
    send_and_sync::<slicemap_ao::Context>();
}

/// A frame open when `resize` discards it, submitted anyway by the host, then `set_radius`
/// before the host waits: the objects that frame uses (the old screen and the old grid's) live
/// until its slot is begun again, so that nothing is destroyed while the GPU runs it. Then a
/// frame equals a fresh module's at the new size and R.
#[test]
fn a_discarded_frame_submitted_anyway_keeps_its_objects_until_its_slot_is_begun() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 48, 40, 2);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        rig.frame(0);
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.own_inputs(cmd) };
        // SAFETY: `cmd` was just begun; the host waited for slot 0's previous frame.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &inputs).unwrap();
        }
        rig.module.resize(40, 32).unwrap();
        rig.submit.submit().unwrap();
        let radius = scene().defaults.radius * 0.8;
        rig.module.set_radius(radius, 4.0).unwrap();
        assert!(
            rig.module.retired_count() >= 2,
            "the discarded frame's screen and grid wait for its slot"
        );
        rig.submit.wait().unwrap();
        rig.gbuffer = Rig::gbuffer(ctx, rig.module.desc());
        rig.readback = Rig::readback(ctx, rig.module.desc());
        let ao = rig.frame(0);
        let expected = fresh(
            ctx,
            &slicemap_ao::ModuleDesc {
                width: 40,
                height: 32,
                radius,
                ..desc
            },
        );
        assert_eq!(max_diff(&ao, &expected), 0.0);
    });
}
