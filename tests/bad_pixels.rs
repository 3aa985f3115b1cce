//! What only the GPU can see: NaN and zero normals, infinite and NaN depths, a host that set
//! `reversed_z` wrongly. Every pixel finishes, the frame completes clean under validation, and
//! the pixels with no finite tangent sphere read 1.

mod common;

use ash::vk;
use common::validated;
use glam::{DMat4, DVec3};
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::scene::cuboid;
use slicemap_ao::tooling::Camera;
use slicemap_ao::vk::barrier::{self, Access};
use slicemap_ao::vk::commands::OneShot;
use slicemap_ao::vk::resources::{Buffer, Image, ImageDesc};
use slicemap_ao::vk::Context;
use slicemap_ao::{
    Aabb, AoInputs, AoModule, MeshRef, ModuleDesc, Motion, NormalEncoding, NormalSpace, ObjectDesc,
};
use std::sync::Arc;

const SIZE: u32 = 64;

/// An image of `format` filled with `data` (rows top first), left sampled by fragment shaders
/// in SHADER_READ_ONLY_OPTIMAL; the staging buffer must live until the submission completes.
fn upload(
    ctx: &Arc<Context>,
    cmd: vk::CommandBuffer,
    format: vk::Format,
    data: &[u8],
) -> (Image, Buffer) {
    let image = Image::new(
        ctx,
        &ImageDesc {
            name: "host input",
            format,
            extent: vk::Extent2D {
                width: SIZE,
                height: SIZE,
            },
            layers: 1,
            usage: vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
            array: false,
            layer_views: false,
        },
    )
    .unwrap();
    let staging =
        Buffer::with_data(ctx, "staging", data, vk::BufferUsageFlags::TRANSFER_SRC).unwrap();
    let d = &ctx.device;
    let range = image.range();
    // The image's old contents are discarded before the copy writes it.
    let to_copy = barrier::image(
        image.image,
        range,
        Access::Nothing,
        Access::TransferWrite,
        true,
    );
    barrier::record(d, cmd, &[to_copy], &[]);
    let region = vk::BufferImageCopy::default()
        .image_subresource(vk::ImageSubresourceLayers {
            aspect_mask: image.aspect,
            mip_level: 0,
            base_array_layer: 0,
            layer_count: 1,
        })
        .image_extent(vk::Extent3D {
            width: SIZE,
            height: SIZE,
            depth: 1,
        });
    unsafe {
        d.cmd_copy_buffer_to_image(
            cmd,
            staging.buffer,
            image.image,
            vk::ImageLayout::TRANSFER_DST_OPTIMAL,
            &[region],
        )
    };
    // The copy completes before the AO pass samples the image.
    let to_read = barrier::image(
        image.image,
        range,
        Access::TransferWrite,
        Access::FragmentSampledRead,
        false,
    );
    barrier::record(d, cmd, &[to_read], &[]);
    (image, staging)
}

fn bytes_of(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|f| f.to_ne_bytes()).collect()
}

/// Pixel columns 0..8: NaN normals; 8..16: zero normals; 16..24: infinite depth; 24..32: NaN
/// depth; the rest: a camera-facing plane through a unit cube, which occludes some of it.
#[test]
fn pixels_without_a_finite_sphere_read_one_and_the_frame_completes() {
    validated(|ctx| {
        let camera = Camera {
            eye: DVec3::new(0.2, 0.1, 5.0),
            target: DVec3::ZERO,
            up: DVec3::Y,
            fovy_degrees: 20.0,
            ortho_height: None,
        };
        let near = 0.1;
        let (view, projection) = (camera.view(), camera.projection(1.0, near));
        let distance = (camera.eye - camera.target).length();
        let plane_depth = (near / distance) as f32;
        let (mut depth, mut normals) = (Vec::new(), Vec::new());
        for _j in 0..SIZE {
            for i in 0..SIZE {
                let (d, n) = match i {
                    0..8 => (plane_depth, [f32::NAN; 3]),
                    8..16 => (plane_depth, [0.0; 3]),
                    16..24 => (f32::INFINITY, [0.0, 0.0, 1.0]),
                    24..32 => (f32::NAN, [0.0, 0.0, 1.0]),
                    _ => (plane_depth, [0.0, 0.0, 1.0]),
                };
                depth.push(d);
                normals.extend_from_slice(&[n[0], n[1], n[2], 0.0]);
            }
        }
        let bounds = Aabb {
            min: DVec3::splat(-1.5),
            max: DVec3::splat(1.5),
        };
        let mut module = AoModule::new(
            ctx,
            &ModuleDesc {
                bounds,
                radius: 0.3,
                voxels_per_radius: 4.0,
                width: SIZE,
                height: SIZE,
                output_format: vk::Format::R16_UNORM,
                frames_in_flight: 1,
                layout: Default::default(),
                ao_scale: 1.0,
                count_loads: false,
                bent_normal_format: None,
                albedo: None,
            },
        )
        .unwrap();
        let cube = cuboid("cube", DVec3::splat(-0.5), DVec3::splat(0.5));
        let vertices: Vec<f32> = (0..cube.triangles.len())
            .flat_map(|t| cube.triangle(t))
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32, 1.0])
            .collect();
        let vertex_buffer = Buffer::with_data(
            ctx,
            "cube",
            &bytes_of(&vertices),
            vk::BufferUsageFlags::VERTEX_BUFFER,
        )
        .unwrap();
        module
            .add_object(ObjectDesc {
                name: "cube".into(),
                mesh: MeshRef {
                    vertex_buffer: vertex_buffer.buffer,
                    vertex_offset: 0,
                    // 16, not 12: with 12, synchronization validation reported the readback
                    // buffer beside it as read by the draw (it seems to size dynamic-stride
                    // vertex reads by the pipeline's static stride, 16).
                    vertex_stride: 16,
                    position_format: vk::Format::R32G32B32_SFLOAT,
                    indices: None,
                    first: 0,
                    count: vertices.len() as u32 / 4,
                    base_vertex: 0,
                },
                world_from_object: DMat4::IDENTITY,
                bounds: Aabb {
                    min: DVec3::splat(-0.5),
                    max: DVec3::splat(0.5),
                },
                motion: Motion::Static,
                surface: false,
                thin_solid_thickness: None,
            })
            .unwrap();
        let readback = Buffer::new(
            ctx,
            "ao readback",
            SIZE as u64 * SIZE as u64 * 2,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )
        .unwrap();
        let submit = OneShot::new(ctx, "bad pixels").unwrap();
        for reversed_z in [true, false] {
            let cmd = submit.begin().unwrap();
            let (depth_image, _s1) = upload(ctx, cmd, vk::Format::D32_SFLOAT, &bytes_of(&depth));
            let (normal_image, _s2) = upload(
                ctx,
                cmd,
                vk::Format::R32G32B32A32_SFLOAT,
                &bytes_of(&normals),
            );
            let layout = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
            let inputs = AoInputs {
                depth: depth_image.view,
                depth_layout: layout,
                normal: normal_image.view,
                normal_layout: layout,
                normal_encoding: NormalEncoding::Xyz,
                normal_space: NormalSpace::World,
                view,
                projection,
                reversed_z,
            };
            module.record_frame(cmd, 0, &inputs).unwrap();
            module.record_ao_readback(cmd, 0, &readback).unwrap();
            submit.submit_and_wait().unwrap();
            let ao: Vec<f32> = readback
                .mapped()
                .unwrap()
                .chunks_exact(2)
                .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32 / 65535.0)
                .collect();
            assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
            let column = |from: u32, to: u32| -> Vec<f32> {
                (0..SIZE * SIZE)
                    .filter(|p| (from..to).contains(&(p % SIZE)))
                    .map(|p| ao[p as usize])
                    .collect()
            };
            if reversed_z {
                for (what, from, to) in [
                    ("NaN normals", 0, 8),
                    ("zero normals", 8, 16),
                    ("infinite depth", 16, 24),
                    ("NaN depth", 24, 32),
                ] {
                    let v = column(from, to);
                    assert!(v.iter().all(|a| *a == 1.0), "{what}: {v:?}");
                }
                let valid = column(32, SIZE);
                assert!(
                    valid.iter().any(|a| *a < 0.9),
                    "the plane through the cube is occluded somewhere"
                );
            }
            // A wrong reversed_z: the frame still completes with AO in [0, 1] (checked above).
            drop((depth_image, normal_image));
        }
        drop(submit);
    });
}
