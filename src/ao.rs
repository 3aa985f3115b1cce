//! `AoPass`: volumetric AO per pixel from the G-buffer and the repacked slicemap (see
//! `glsl/ao.frag` for the estimator). Output: `ao`, R16_UNORM, 1 = unoccluded.

use crate::error::Result;
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{set_viewport, DescriptorSet, GraphicsDesc, Pipeline};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use glam::DMat4;
use std::sync::Arc;

pub const AO_FORMAT: vk::Format = vk::Format::R16_UNORM;

/// Lift of the tangent sphere's centre beyond R, in voxels: half a voxel keeps the filled
/// voxels of the shaded surface itself out of the sphere; 1/256 more absorbs depth
/// reconstruction error.
pub const SURFACE_OFFSET_VOXELS: f32 = 0.5 + 1.0 / 256.0;

#[repr(C)]
#[derive(Clone, Copy)]
struct Push {
    voxel_from_ndc: [f32; 16],
    radius: f32,
    offset: f32,
    depth_axis: i32,
    pad: i32,
}

pub struct AoPass {
    ctx: Arc<Context>,
    pub extent: vk::Extent2D,
    pub ao: Image,
    pipeline: Pipeline,
    set: DescriptorSet,
}

impl AoPass {
    pub fn new(
        ctx: &Arc<Context>,
        extent: vk::Extent2D,
        depth: &Image,
        normal: &Image,
        slicemap: &Image,
    ) -> Result<Self> {
        let ao = Image::new(
            ctx,
            &ImageDesc {
                name: "ambient occlusion",
                format: AO_FORMAT,
                extent,
                layers: 1,
                usage: vk::ImageUsageFlags::COLOR_ATTACHMENT
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::SAMPLED,
                array: false,
                layer_views: false,
            },
        )?;
        let set = DescriptorSet::new(
            ctx,
            "ao",
            vk::ShaderStageFlags::FRAGMENT,
            &[vk::DescriptorType::COMBINED_IMAGE_SAMPLER; 3],
        )?;
        let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
        set.write_image(
            0,
            sampled,
            depth.view,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        set.write_image(
            1,
            sampled,
            normal.view,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        set.write_image(2, sampled, slicemap.view, vk::ImageLayout::GENERAL);
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc {
                name: "ao",
                vertex: shaders::AO_VERT,
                fragment: shaders::AO_FRAG,
                vertex_stride: 0,
                attributes: &[],
                color_formats: &[AO_FORMAT],
                depth_format: None,
                logic_op: None,
                set_layouts: &[set.layout],
                push_constant_size: std::mem::size_of::<Push>() as u32,
            },
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            extent,
            ao,
            pipeline,
            set,
        })
    }

    /// Expects depth and normal sampled in SHADER_READ_ONLY_OPTIMAL, the slicemap sampled in
    /// GENERAL, and `ao` writable as a colour attachment (the caller's barriers).
    /// `world_from_ndc` is the inverse of the camera's clip-from-world matrix.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        grid: &SliceGrid,
        world_from_ndc: DMat4,
        voxels_per_radius: f32,
    ) {
        let d = &self.ctx.device;
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(self.ao.view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::DONT_CARE)
            .store_op(vk::AttachmentStoreOp::STORE)];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent: self.extent,
            })
            .layer_count(1)
            .color_attachments(&color);
        unsafe { d.cmd_begin_rendering(cmd, &info) };
        set_viewport(d, cmd, self.extent);
        self.pipeline.bind(cmd, &[self.set.set]);
        let m = (grid.voxel_from_world() * world_from_ndc)
            .as_mat4()
            .to_cols_array();
        self.pipeline.push(
            cmd,
            &Push {
                voxel_from_ndc: m,
                radius: voxels_per_radius,
                offset: SURFACE_OFFSET_VOXELS,
                depth_axis: grid.depth_axis as i32,
                pad: 0,
            },
        );
        unsafe {
            d.cmd_draw(cmd, 3, 1, 0, 0);
            d.cmd_end_rendering(cmd);
        }
    }
}
