//! `GBufferPass`: depth (D32, reversed Z, infinite far plane) and world-space normals
//! (RGBA16F) from the camera, for the image-space AO pass.

use crate::error::Result;
use crate::geometry::{SceneGeometry, VERTEX_STRIDE};
use crate::shaders;
use crate::vk::pipeline::{set_viewport, GraphicsDesc, Pipeline};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use glam::{DMat4, DVec3};
use std::sync::Arc;

/// Depth image format: reversed Z, cleared to 0 (no geometry).
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// Normal image format: xyz the unit world-space normal facing the camera, w 0; cleared to 0.
pub const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

#[repr(C)]
#[derive(Clone, Copy)]
struct Push {
    clip_from_local: [f32; 16],
    eye_local: [f32; 4],
    /// Rotation part of world-from-object, for normals (columns, std430 mat3).
    world_from_local: [[f32; 4]; 3],
}

/// The G-buffer pass of the standalone host: a depth and a normal image it owns, drawn from a
/// [`SceneGeometry`] with per-object transforms.
pub struct GBufferPass {
    ctx: Arc<Context>,
    /// Size of both images, in pixels.
    pub extent: vk::Extent2D,
    /// Depth image ([`DEPTH_FORMAT`]; DEPTH_STENCIL_ATTACHMENT, SAMPLED and TRANSFER_SRC usage).
    pub depth: Image,
    /// Normal image ([`NORMAL_FORMAT`]; COLOR_ATTACHMENT and SAMPLED usage).
    pub normal: Image,
    pipeline: Pipeline,
}

impl GBufferPass {
    /// Creates the images (contents undefined) and the pipeline.
    ///
    /// # Errors
    /// [`Error::Vulkan`](crate::Error::Vulkan) or [`Error::Memory`](crate::Error::Memory) when
    /// creating an object fails.
    pub fn new(ctx: &Arc<Context>, extent: vk::Extent2D) -> Result<Self> {
        let image = |name, format, usage| {
            Image::new(
                ctx,
                &ImageDesc {
                    name,
                    format,
                    extent,
                    layers: 1,
                    usage: usage | vk::ImageUsageFlags::SAMPLED,
                    array: false,
                    layer_views: false,
                },
            )
        };
        let depth = image(
            "gbuffer depth",
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
        )?;
        let normal = image(
            "gbuffer normal",
            NORMAL_FORMAT,
            vk::ImageUsageFlags::COLOR_ATTACHMENT,
        )?;
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc {
                name: "gbuffer",
                vertex: shaders::GBUFFER_VERT,
                fragment: shaders::GBUFFER_FRAG,
                vertex_stride: VERTEX_STRIDE,
                attributes: &[
                    SceneGeometry::position_attribute(),
                    SceneGeometry::normal_attribute(),
                ],
                color_formats: &[NORMAL_FORMAT],
                depth_format: Some(DEPTH_FORMAT),
                logic_op: None,
                set_layouts: &[],
                push_constant_size: std::mem::size_of::<Push>() as u32,
                dynamic_vertex_stride: false,
            },
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            extent,
            depth,
            normal,
            pipeline,
        })
    }

    /// Expects depth and normal writable as attachments (the caller's barriers); clears both.
    /// `world_from_object` holds one rigid transform per object of `geometry`, applied to its
    /// local vertices (`SceneGeometry::rest_transforms` puts each object where the scene has it).
    /// Matrices are in f64: each object's is composed before the cast to f32.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        geometry: &SceneGeometry,
        world_from_object: &[DMat4],
        clip_from_world: DMat4,
        eye: DVec3,
    ) {
        let d = &self.ctx.device;
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(self.normal.view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue { float32: [0.0; 4] },
            })];
        // Reversed Z: 0 is infinitely far, and marks pixels that see no geometry.
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(self.depth.view)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: self.extent,
            })
            .layer_count(1)
            .color_attachments(&color)
            .depth_attachment(&depth);
        unsafe { d.cmd_begin_rendering(cmd, &info) };
        set_viewport(d, cmd, self.extent);
        self.pipeline.bind(cmd, &[]);
        geometry.bind(d, cmd);
        for (o, world_from_local) in geometry.objects.iter().zip(world_from_object) {
            let m = (clip_from_world * *world_from_local)
                .as_mat4()
                .to_cols_array();
            let e = world_from_local.inverse().transform_point3(eye);
            let r = glam::DMat3::from_mat4(*world_from_local).as_mat3();
            let col = |c: glam::Vec3| [c.x, c.y, c.z, 0.0];
            self.pipeline.push(
                cmd,
                &Push {
                    clip_from_local: m,
                    eye_local: [e.x as f32, e.y as f32, e.z as f32, 1.0],
                    world_from_local: [col(r.x_axis), col(r.y_axis), col(r.z_axis)],
                },
            );
            unsafe { d.cmd_draw(cmd, o.vertex_count, 1, o.first_vertex, 0) };
        }
        unsafe { d.cmd_end_rendering(cmd) };
    }
}
