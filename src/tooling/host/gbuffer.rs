//! `GBufferPass`: depth and normals from the camera, for the image-space AO pass, in any of
//! the conventions a host engine may use ([`GBufferLayout`]): the standalone renderer's own
//! (D32, reversed Z with an infinite far plane, RGBA16F world normals) by default.

use crate::error::Result;
use crate::shaders;
use crate::tooling::host::geometry::{SceneGeometry, VERTEX_STRIDE};
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::{begin_rendering, GraphicsDesc, Pipeline};
use crate::vk::resources::{Buffer, Image, ImageDesc};
use crate::vk::Context;
use crate::{AoInputs, NormalEncoding, NormalSpace};
use ash::vk;
use glam::{DMat3, DMat4};
use std::sync::Arc;

/// The default depth image format: reversed Z, cleared to 0 (no geometry).
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// The default normal image format: xyz the unit world-space normal facing the camera, w 0;
/// cleared to 0.
pub const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

/// How a G-buffer stores depth and normals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GBufferLayout {
    /// Any depth format the device can render and sample (D16_UNORM and D32_SFLOAT tested).
    pub depth_format: vk::Format,
    /// Reversed Z (clear 0, GREATER) or not (clear 1, LESS); the projection must match.
    pub reversed_z: bool,
    /// A colour-attachment format able to hold `normal_encoding` (e.g. RGBA16F for `Xyz`,
    /// RGBA8_UNORM for `XyzUnorm`, RG16_SNORM for `Octahedral`).
    pub normal_format: vk::Format,
    /// How the normal is stored in the normal image.
    pub normal_encoding: NormalEncoding,
    /// The space the normal is stored in (view space uses the camera's view matrix).
    pub normal_space: NormalSpace,
}

impl Default for GBufferLayout {
    fn default() -> Self {
        Self {
            depth_format: DEPTH_FORMAT,
            reversed_z: true,
            normal_format: NORMAL_FORMAT,
            normal_encoding: NormalEncoding::Xyz,
            normal_space: NormalSpace::World,
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    clip_from_local: [f32; 16],
    /// xyz: the camera in the object's frame (perspective) or the direction toward it
    /// (orthographic); w: the normal encoding (0, 1, 2), plus 4 when orthographic.
    eye_local: [f32; 4],
    /// Rotation from the object's frame to the normal space (columns, std430 mat3).
    normal_from_local: [[f32; 4]; 3],
}

/// The G-buffer pass of the standalone host: a depth and a normal image it owns, drawn from a
/// [`SceneGeometry`] with per-object transforms.
pub struct GBufferPass {
    ctx: Arc<Context>,
    /// Size of both images, in pixels.
    pub extent: vk::Extent2D,
    /// The conventions the images follow (treat as read-only).
    pub layout: GBufferLayout,
    /// Depth image (`layout.depth_format`; DEPTH_STENCIL_ATTACHMENT, SAMPLED and TRANSFER_SRC
    /// usage).
    pub depth: Image,
    /// Normal image (`layout.normal_format`; COLOR_ATTACHMENT, SAMPLED and TRANSFER_SRC usage).
    pub normal: Image,
    pipeline: Pipeline,
    /// Last access of each image, for the next barrier.
    depth_access: Access,
    normal_access: Access,
}

impl GBufferPass {
    /// Creates the images (contents undefined) and the pipeline.
    ///
    /// # Errors
    /// [`Error::Vulkan`](crate::Error::Vulkan) or [`Error::Memory`](crate::Error::Memory) when
    /// creating an object fails.
    pub fn new(ctx: &Arc<Context>, extent: vk::Extent2D) -> Result<Self> {
        Self::with_layout(ctx, extent, GBufferLayout::default())
    }

    /// Like [`Self::new`], with the images and pipeline following `layout`.
    ///
    /// # Errors
    /// As [`Self::new`]; a format the device cannot render or sample fails image or pipeline
    /// creation.
    pub fn with_layout(
        ctx: &Arc<Context>,
        extent: vk::Extent2D,
        layout: GBufferLayout,
    ) -> Result<Self> {
        let image = |name, format, usage| {
            Image::new(
                ctx,
                &ImageDesc::single(name, format, extent, usage | vk::ImageUsageFlags::SAMPLED),
            )
        };
        let depth = image(
            "gbuffer depth",
            layout.depth_format,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
        )?;
        let normal = image(
            "gbuffer normal",
            layout.normal_format,
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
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
                color_formats: &[layout.normal_format],
                depth_format: Some(layout.depth_format),
                push_constant_size: std::mem::size_of::<Push>() as u32,
                depth_compare: if layout.reversed_z {
                    vk::CompareOp::GREATER
                } else {
                    vk::CompareOp::LESS
                },
                ..Default::default()
            },
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            extent,
            layout,
            depth,
            normal,
            pipeline,
            depth_access: Access::Nothing,
            normal_access: Access::Nothing,
        })
    }

    /// Records the G-buffer for the AO pass, with the barriers on both sides, and returns the
    /// AO pass's inputs for it: depth and normals sampled in SHADER_READ_ONLY_OPTIMAL.
    ///
    /// # Safety
    /// `cmd` is this device's, recording, outside a render pass; `geometry` and this pass live
    /// until the submission completes.
    pub unsafe fn record_for_ao(
        &mut self,
        cmd: vk::CommandBuffer,
        geometry: &SceneGeometry,
        world_from_object: &[DMat4],
        view: DMat4,
        projection: DMat4,
    ) -> AoInputs {
        let d = &self.ctx.device;
        let (depth, normal) = (&self.depth, &self.normal);
        barrier::record(
            d,
            cmd,
            &[
                // Depth and normals are rewritten after their last readers (the last AO pass).
                barrier::image(
                    depth.handle(),
                    depth.range(),
                    self.depth_access,
                    Access::DepthAttachmentWrite,
                    true,
                ),
                barrier::image(
                    normal.handle(),
                    normal.range(),
                    self.normal_access,
                    Access::ColorAttachmentWrite,
                    true,
                ),
            ],
            &[],
        );
        self.record(cmd, geometry, world_from_object, view, projection);
        let sampled = Access::FragmentSampledRead;
        barrier::record(
            d,
            cmd,
            &[
                // The depth and normal writes complete before the AO pass samples them.
                barrier::image(
                    depth.handle(),
                    depth.range(),
                    Access::DepthAttachmentWrite,
                    sampled,
                    false,
                ),
                barrier::image(
                    normal.handle(),
                    normal.range(),
                    Access::ColorAttachmentWrite,
                    sampled,
                    false,
                ),
            ],
            &[],
        );
        self.depth_access = sampled;
        self.normal_access = sampled;
        AoInputs {
            depth: depth.view(),
            depth_layout: sampled.layout(),
            normal: normal.view(),
            normal_layout: sampled.layout(),
            normal_encoding: self.layout.normal_encoding,
            normal_space: self.layout.normal_space,
            view,
            projection,
            reversed_z: self.layout.reversed_z,
        }
    }

    /// Records a copy of the depth image (f32 or u16 texels, rows top first) into `buffer`.
    ///
    /// # Safety
    /// `cmd` is this device's, recording outside a render pass; `buffer` has TRANSFER_DST
    /// usage, holds the image and lives until the submission completes.
    pub unsafe fn record_depth_readback(&mut self, cmd: vk::CommandBuffer, buffer: &Buffer) {
        let (prev, b) = (self.depth_access, buffer.handle());
        self.depth_access = unsafe { self.depth.record_copy_to_buffer(cmd, prev, b, 0) };
    }

    /// Records a copy of the normal image (texels of `layout.normal_format`, rows top first)
    /// into `buffer`.
    ///
    /// # Safety
    /// As [`Self::record_depth_readback`].
    pub unsafe fn record_normal_readback(&mut self, cmd: vk::CommandBuffer, buffer: &Buffer) {
        let (prev, b) = (self.normal_access, buffer.handle());
        self.normal_access = unsafe { self.normal.record_copy_to_buffer(cmd, prev, b, 0) };
    }

    /// Expects depth and normal writable as attachments (the caller's barriers); clears both.
    /// `world_from_object` holds one rigid transform per object of `geometry`, applied to its
    /// local vertices (`SceneGeometry::rest_transforms` puts each object where the scene has it).
    /// Matrices are in f64: each object's is composed before the cast to f32.
    pub(crate) fn record(
        &self,
        cmd: vk::CommandBuffer,
        geometry: &SceneGeometry,
        world_from_object: &[DMat4],
        view: DMat4,
        projection: DMat4,
    ) {
        let d = &self.ctx.device;
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(self.normal.view())
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue { float32: [0.0; 4] },
            })];
        // The far value marks pixels that see no geometry: 0 with reversed Z.
        let far = if self.layout.reversed_z { 0.0 } else { 1.0 };
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(self.depth.view())
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: far,
                    stencil: 0,
                },
            });
        begin_rendering(d, cmd, self.extent, &color, Some(&depth));
        self.pipeline.bind(cmd, &[]);
        geometry.bind(d, cmd);
        // The camera as a homogeneous point: the eye, or for an orthographic (affine)
        // projection the point at infinity toward the camera (view space +z).
        let orthographic = projection.w_axis.w != 0.0;
        let eye = if orthographic {
            view.inverse().z_axis
        } else {
            view.inverse().w_axis
        };
        let normal_from_world = match self.layout.normal_space {
            NormalSpace::World => DMat3::IDENTITY,
            NormalSpace::View => DMat3::from_mat4(view),
        };
        let encoding = match self.layout.normal_encoding {
            NormalEncoding::Xyz => 0.0,
            NormalEncoding::XyzUnorm => 1.0,
            NormalEncoding::Octahedral => 2.0,
        } + if orthographic { 4.0 } else { 0.0 };
        for (o, world_from_local) in geometry.objects.iter().zip(world_from_object) {
            let m = (projection * view * *world_from_local)
                .as_mat4()
                .to_cols_array();
            let e = world_from_local.inverse() * eye;
            let e = if orthographic {
                e.truncate()
            } else {
                e.truncate() / e.w
            };
            let r = (normal_from_world * DMat3::from_mat4(*world_from_local)).as_mat3();
            let col = |c: glam::Vec3| [c.x, c.y, c.z, 0.0];
            let push = Push {
                clip_from_local: m,
                eye_local: [e.x as f32, e.y as f32, e.z as f32, encoding],
                normal_from_local: [col(r.x_axis), col(r.y_axis), col(r.z_axis)],
            };
            self.pipeline.push(cmd, &push);
            unsafe { d.cmd_draw(cmd, o.vertex_count, 1, o.first_vertex, 0) };
        }
        unsafe { d.cmd_end_rendering(cmd) };
    }
}
