//! Hostile host input: what the CPU can see is a clear `Err` (recording outside a frame, bad
//! strides and index types, non-finite transforms and matrices, a host target of the wrong
//! format, size or usage (STORAGE at half resolution), short or wrong readback
//! buffers, a Vulkan 1.2 instance or missing features); what only the GPU sees (NaN and zero
//! normals, NaN and infinite depth, the wrong `reversed_z`) still finishes every pixel, with a
//! completed frame clean under synchronization validation.

mod common;

use ash::vk;
use common::rig::{module_desc, record_image_barriers, unorm16, Rig};
use common::validated;
use glam::{DMat4, DVec3};
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::gpu::{image_barrier, Access, Buffer, Image, ImageDesc};
use slicemap_ao::tooling::Scene;
use slicemap_ao::AoScale;
use slicemap_ao::{create_allocator, Context, EnabledFeatures, HostDevice};
use slicemap_ao::{
    AoInputs, AoModule, AoTarget, Error, Estimator, MeshRef, ModuleDesc, NormalEncoding,
    NormalSpace,
};
use std::sync::{Arc, Mutex};

fn scene() -> Scene {
    Scene::builtin("default").unwrap()
}

#[test]
fn recording_outside_an_open_frame_is_an_error() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 16, 16, 2);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let cmd = rig.submit.begin().unwrap();
        let m = &mut rig.module;
        // SAFETY: `cmd` was just begun; it is submitted and waited for below.
        unsafe {
            assert!(m.record_voxelize(cmd, 0).is_err(), "no begin_frame");
            assert!(m.record_repack(cmd, 0).is_err(), "no begin_frame");
            assert!(m.frame_submitted(0).is_err(), "nothing open");
            m.begin_frame(cmd, 0).unwrap();
            assert!(m.record_voxelize(cmd, 1).is_err(), "another slot");
            let other = vk::CommandBuffer::null();
            assert!(
                m.record_voxelize(other, 0).is_err(),
                "another command buffer"
            );
            assert!(m.frame_submitted(1).is_err(), "slot 1 is not open");
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}

#[test]
fn bad_strides_and_index_types_are_refused() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 16, 16, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let good = rig
            .geometry
            .object_desc(0, slicemap_ao::Motion::Static, rig.module.grid());
        let with = |mesh: MeshRef| slicemap_ao::ObjectDesc {
            mesh,
            ..good.clone()
        };
        let stride0 = with(MeshRef {
            vertex_stride: 0,
            ..good.mesh
        });
        let stride8 = with(MeshRef {
            vertex_stride: 8,
            ..good.mesh
        });
        let max_stride = ctx.limits().max_vertex_input_binding_stride;
        let too_wide = with(MeshRef {
            vertex_stride: max_stride + 4,
            ..good.mesh
        });
        let uint8 = with(MeshRef {
            indices: Some(slicemap_ao::IndexRef {
                buffer: good.mesh.vertex_buffer,
                offset: 0,
                index_type: vk::IndexType::UINT8_EXT,
            }),
            ..good.mesh
        });
        let misaligned = with(MeshRef {
            indices: Some(slicemap_ao::IndexRef {
                buffer: good.mesh.vertex_buffer,
                offset: 2,
                index_type: vk::IndexType::UINT32,
            }),
            ..good.mesh
        });
        for (bad, why) in [
            (stride0, "stride 0"),
            (stride8, "stride smaller than a position"),
            (too_wide, "stride over maxVertexInputBindingStride"),
            (uint8, "8-bit indices"),
            (misaligned, "misaligned indices"),
        ] {
            // SAFETY: refused, so never read; the buffer is the rig's anyway.
            let r = unsafe { rig.module.add_object(bad) };
            assert!(matches!(r, Err(Error::InvalidArgument(_))), "{why}: {r:?}");
        }
        // The refused objects left nothing: the frame is the scene's.
        let ao = rig.frame(0);
        assert!(ao.iter().any(|a| *a < 0.95));
    });
}

#[test]
fn non_finite_transforms_and_matrices_are_refused() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 16, 16, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let good = rig
            .geometry
            .object_desc(0, slicemap_ao::Motion::Dynamic, rig.module.grid());
        let inf = slicemap_ao::ObjectDesc {
            world_from_object: DMat4::from_translation(DVec3::new(f64::INFINITY, 0.0, 0.0)),
            ..good.clone()
        };
        // SAFETY: the rig's buffers outlive the module.
        assert!(unsafe { rig.module.add_object(inf) }.is_err());
        let id = unsafe { rig.module.add_object(good) }.unwrap();
        assert!(rig
            .module
            .set_transform(id, DMat4::from_scale(DVec3::splat(f64::NAN)))
            .is_err());
        let host_target = rig.target();
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.own_inputs(cmd) };
        let nan_view = AoInputs {
            view: DMat4::from_cols_array(&[f64::NAN; 16]),
            ..inputs
        };
        let singular = AoInputs {
            projection: DMat4::ZERO,
            ..inputs
        };
        // SAFETY: `cmd` was just begun; the G-buffer lives in the rig.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            assert!(rig.module.record_ao(cmd, 0, &nan_view, None).is_err());
            assert!(rig.module.record_ao(cmd, 0, &singular, None).is_err());
            // A host target of another format or size, or without COLOR_ATTACHMENT usage.
            let target = host_target.ao_target();
            for bad in [
                AoTarget {
                    format: vk::Format::R8_UNORM,
                    ..target
                },
                AoTarget {
                    extent: vk::Extent2D {
                        width: 17,
                        height: 16,
                    },
                    ..target
                },
                AoTarget {
                    usage: vk::ImageUsageFlags::SAMPLED,
                    ..target
                },
            ] {
                let e = rig.module.record_ao(cmd, 0, &inputs, Some(&bad));
                assert!(
                    matches!(e, Err(Error::InvalidArgument(_))),
                    "{bad:?}: {e:?}"
                );
            }
            rig.module.record_ao(cmd, 0, &inputs, None).unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}

/// At half resolution the upsample writes the target from a compute pass: a host target
/// without STORAGE usage is refused before anything is recorded; the module's own image works.
#[test]
fn half_resolution_refuses_a_target_without_storage_usage() {
    validated(|ctx| {
        let desc = slicemap_ao::ModuleDesc {
            ao_scale: AoScale::Half,
            ..module_desc(&scene(), 16, 16, 1)
        };
        let mut rig = Rig::new(ctx, &scene(), &desc);
        // COLOR_ATTACHMENT | TRANSFER_SRC: enough at full resolution, not here.
        let host_target = rig.target();
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.own_inputs(cmd) };
        // SAFETY: `cmd` was just begun; the G-buffer lives in the rig.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            let e = rig
                .module
                .record_ao(cmd, 0, &inputs, Some(&host_target.ao_target()));
            assert!(
                matches!(&e, Err(Error::InvalidArgument(m)) if m.contains("STORAGE")),
                "{e:?}"
            );
            rig.module.record_ao(cmd, 0, &inputs, None).unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}

#[test]
fn short_or_misaligned_readbacks_are_refused() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 16, 16, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        rig.frame(0);
        let short = Buffer::new(
            ctx,
            "short",
            16 * 16 * 2 - 1,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )
        .unwrap();
        let room = Buffer::new(
            ctx,
            "room for one image",
            16 * 16 * 2 + 1,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )
        .unwrap();
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; submitted and waited for below.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            assert!(rig
                .module
                .record_ao_readback(cmd, 0, short.handle(), 0, short.size())
                .is_err());
            // An R16 image at an odd byte offset.
            let misaligned = rig
                .module
                .record_ao_readback(cmd, 0, room.handle(), 1, 16 * 16 * 2);
            assert!(misaligned.is_err());
            assert!(rig
                .module
                .record_slicemap_readback(cmd, short.handle(), 0, short.size())
                .is_err());
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}

#[test]
fn a_vulkan_1_2_instance_or_a_device_without_the_features_is_an_error() {
    validated(|ctx| {
        let allocator = create_allocator(&ctx.instance, &ctx.device, ctx.physical_device).unwrap();
        let allocator = Arc::new(Mutex::new(allocator));
        let host = |api: u32, enabled: EnabledFeatures| HostDevice {
            entry: ctx.entry.clone(),
            instance: ctx.instance.clone(),
            instance_api_version: api,
            physical_device: ctx.physical_device,
            device: ctx.device.clone(),
            enabled,
            queue_family: ctx.queue_family,
            allocator: allocator.clone(),
            debug_utils: false,
        };
        let all = *ctx.enabled_features();
        // SAFETY: the test context's objects, alive for the whole closure; only the stated
        // API version and features are false, and those calls must fail before using them.
        let r = unsafe { Context::from_host(host(vk::API_VERSION_1_2, all)) };
        assert!(
            matches!(&r, Err(Error::Unsupported(m)) if m.contains("1.2")),
            "{:?}",
            r.err()
        );
        let no_push = EnabledFeatures {
            push_descriptor: false,
            ..all
        };
        let r = unsafe { Context::from_host(host(vk::API_VERSION_1_3, no_push)) };
        assert!(
            matches!(&r, Err(Error::Unsupported(m)) if m.contains("VK_KHR_push_descriptor")),
            "{:?}",
            r.err()
        );
        let no_sync2 = EnabledFeatures {
            synchronization2: false,
            ..all
        };
        let r = unsafe { Context::from_host(host(vk::API_VERSION_1_3, no_sync2)) };
        assert!(matches!(&r, Err(Error::Unsupported(m)) if m.contains("synchronization2")));
        // The optional feature: counting loads is refused when the host did not enable it.
        let without_atomics = EnabledFeatures {
            fragment_stores_and_atomics: false,
            ..all
        };
        let hosted =
            unsafe { Context::from_host(host(vk::API_VERSION_1_3, without_atomics)) }.unwrap();
        let desc = slicemap_ao::ModuleDesc {
            count_loads: true,
            ..module_desc(&scene(), 16, 16, 1)
        };
        assert!(matches!(
            AoModule::new(&hosted, &desc),
            Err(Error::Unsupported(_))
        ));
        drop(hosted);
        drop(allocator);
    });
}

#[test]
fn the_wrong_reversed_z_still_finishes_every_pixel() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 32, 24, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let right = rig.frame(0);
        let depth = Buffer::new(
            ctx,
            "depth",
            32 * 24 * 4,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )
        .unwrap();
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.own_inputs(cmd) };
        let wrong = AoInputs {
            reversed_z: false,
            ..inputs
        };
        // SAFETY: `cmd` was just begun; the G-buffer and readbacks live until the wait.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &wrong).unwrap();
            rig.module
                .record_ao_readback(cmd, 0, rig.readback.handle(), 0, rig.readback.size())
                .unwrap();
            rig.gbuffer.record_depth_readback(cmd, &depth);
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
        let ao = unorm16(&rig.readback);
        let depths: Vec<f32> = depth
            .mapped()
            .unwrap()
            .chunks_exact(4)
            .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
        let background: Vec<usize> = (0..depths.len()).filter(|&i| depths[i] == 0.0).collect();
        assert!(!background.is_empty() && background.len() < depths.len());
        // Reversed Z's "no geometry" (0) read as standard Z unprojects to infinity: AO 1.
        assert!(background.iter().all(|&i| ao[i] == 1.0));
        // With an infinite reversed projection the flag only says which depth is "no
        // geometry", and that depth unprojects to infinity either way: the image is unchanged.
        assert_eq!(right, ao);
    });
}

/// A sampled image of `format` filled with `bytes`, left in SHADER_READ_ONLY_OPTIMAL with the
/// upload visible to fragment-shader reads.
fn uploaded(
    ctx: &Arc<Context>,
    cmd: vk::CommandBuffer,
    format: vk::Format,
    extent: vk::Extent2D,
    bytes: &[u8],
) -> (Image, Buffer) {
    let image = Image::new(
        ctx,
        &ImageDesc {
            name: "hostile input",
            format,
            extent,
            layers: 1,
            usage: vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
            array: false,
            layer_views: false,
        },
    )
    .unwrap();
    let staging = Buffer::with_data(
        ctx,
        "hostile staging",
        bytes,
        vk::BufferUsageFlags::TRANSFER_SRC,
    )
    .unwrap();
    let d = &ctx.device;
    // Nothing earlier: the image is new.
    let to_dst = image_barrier(
        image.handle(),
        image.range(),
        Access::Nothing,
        Access::TransferWrite,
        true,
    );
    // SAFETY: the caller's `cmd` is recording; the image and staging buffer are returned to it.
    unsafe { record_image_barriers(d, cmd, &[to_dst]) };
    let region = vk::BufferImageCopy::default()
        .image_subresource(vk::ImageSubresourceLayers {
            aspect_mask: image.aspect(),
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        })
        .image_extent(vk::Extent3D {
            width: extent.width,
            height: extent.height,
            depth: 1,
        });
    unsafe {
        d.cmd_copy_buffer_to_image(
            cmd,
            staging.handle(),
            image.handle(),
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[region],
        )
    };
    // The upload completes before the AO pass samples the image.
    let to_read = image_barrier(
        image.handle(),
        image.range(),
        Access::TransferWrite,
        Access::FragmentSampledRead,
        false,
    );
    // SAFETY: as above.
    unsafe { record_image_barriers(d, cmd, &[to_read]) };
    (image, staging)
}

#[test]
fn nan_and_zero_normals_and_non_finite_depth_finish_every_pixel() {
    for estimator in [Estimator::Sphere, Estimator::cosine()] {
        non_finite_inputs_read_one(estimator);
    }
}

fn non_finite_inputs_read_one(estimator: Estimator) {
    validated(|ctx| {
        let (w, h) = (16u32, 16u32);
        let desc = ModuleDesc {
            estimator,
            ..module_desc(&scene(), w, h, 1)
        };
        let mut rig = Rig::new(ctx, &scene(), &desc);
        // Columns by depth: valid, NaN, +Inf, -Inf; rows by normal: valid, NaN, zero, +Inf.
        let depth_of =
            |x: u32| [0.5f32, f32::NAN, f32::INFINITY, f32::NEG_INFINITY][x as usize % 4];
        let normal_of = |y: u32| match y % 4 {
            0 => [0.0f32, 1.0, 0.0, 0.0],
            1 => [f32::NAN; 4],
            2 => [0.0; 4],
            _ => [f32::INFINITY, 0.0, 0.0, 0.0],
        };
        let mut depth_bytes = Vec::new();
        let mut normal_bytes = Vec::new();
        for y in 0..h {
            for x in 0..w {
                depth_bytes.extend_from_slice(&depth_of(x).to_ne_bytes());
                for c in normal_of(y) {
                    normal_bytes.extend_from_slice(&c.to_ne_bytes());
                }
            }
        }
        let extent = vk::Extent2D {
            width: w,
            height: h,
        };
        let cmd = rig.submit.begin().unwrap();
        let (depth, _s1) = uploaded(ctx, cmd, vk::Format::D32_SFLOAT, extent, &depth_bytes);
        let (normal, _s2) = uploaded(
            ctx,
            cmd,
            vk::Format::R32G32B32A32_SFLOAT,
            extent,
            &normal_bytes,
        );
        let inputs = AoInputs {
            depth: depth.view(),
            depth_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            normal: normal.view(),
            normal_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            normal_encoding: NormalEncoding::Xyz,
            normal_space: NormalSpace::World,
            view: rig.camera.view(),
            projection: rig.projection(),
            reversed_z: true,
        };
        // SAFETY: `cmd` was just begun; the images live until the wait.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &inputs).unwrap();
            rig.module
                .record_ao_readback(cmd, 0, rig.readback.handle(), 0, rig.readback.size())
                .unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
        let ao = unorm16(&rig.readback);
        for y in 0..h {
            for x in 0..w {
                let a = ao[(y * w + x) as usize];
                assert!(
                    (0.0..=1.0).contains(&a),
                    "{estimator:?}, pixel ({x}, {y}): {a}"
                );
                if x % 4 != 0 || y % 4 != 0 {
                    assert_eq!(
                        a, 1.0,
                        "{estimator:?}: pixel ({x}, {y}) has a non-finite input"
                    );
                }
            }
        }
    });
}

/// A radius so small that the scene spans more voxels than f32 coordinates hold exactly is an
/// `Error::Grid` from `new` and from `set_radius` (which then leaves the module as it was),
/// never a wrapped slice count or a panic.
#[test]
fn a_vanishing_radius_is_a_grid_error() {
    validated(|ctx| {
        for radius in [3e-9, 4e-9, 1e-6, 1e-12, 1e-30] {
            let desc = ModuleDesc {
                radius,
                ..module_desc(&scene(), 16, 16, 2)
            };
            match AoModule::new(ctx, &desc) {
                Err(Error::Grid(message)) => assert!(
                    message.contains("smallest radius"),
                    "radius {radius}: {message}"
                ),
                Err(e) => panic!("radius {radius}: {e}"),
                Ok(_) => panic!("radius {radius} accepted"),
            }
        }
        let mut rig = Rig::new(ctx, &scene(), &module_desc(&scene(), 16, 16, 2));
        let grid = *rig.module.grid();
        for radius in [3e-9, 1e-12] {
            assert!(matches!(
                rig.module.set_radius(radius, 4.0),
                Err(Error::Grid(_))
            ));
            assert_eq!(*rig.module.grid(), grid, "radius {radius} changed the grid");
        }
        // Still renders.
        let cmd = rig.submit.begin().unwrap();
        let mut gbuffer = Rig::gbuffer(ctx, rig.module.desc());
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.inputs(cmd, &mut gbuffer, &rig.camera.clone()) };
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_frame(cmd, 0, &inputs).unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}

/// Input layouts a sampled image cannot be read in (UNDEFINED, PRESENT_SRC_KHR, a transfer
/// layout) are refused before anything is recorded; the frame then records and submits clean.
#[test]
fn input_layouts_a_sampler_cannot_read_are_refused() {
    validated(|ctx| {
        let desc = module_desc(&scene(), 16, 16, 1);
        let mut rig = Rig::new(ctx, &scene(), &desc);
        let cmd = rig.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        let inputs = unsafe { rig.own_inputs(cmd) };
        let bad = [
            AoInputs {
                depth_layout: vk::ImageLayout::UNDEFINED,
                ..inputs
            },
            AoInputs {
                normal_layout: vk::ImageLayout::PRESENT_SRC_KHR,
                ..inputs
            },
            AoInputs {
                depth_layout: vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                ..inputs
            },
            AoInputs {
                normal_layout: vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
                ..inputs
            },
        ];
        // SAFETY: `cmd` was just begun; the G-buffer lives until the wait.
        unsafe {
            rig.module.begin_frame(cmd, 0).unwrap();
            rig.module.record_voxelize(cmd, 0).unwrap();
            rig.module.record_repack(cmd, 0).unwrap();
            for b in &bad {
                let r = rig.module.record_ao(cmd, 0, b, None);
                assert!(matches!(r, Err(Error::InvalidArgument(_))), "{b:?}: {r:?}");
            }
            rig.module.record_ao(cmd, 0, &inputs, None).unwrap();
        }
        rig.submit.submit_and_wait().unwrap();
        rig.module.frame_submitted(0).unwrap();
    });
}
