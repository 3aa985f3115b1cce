//! `UpsamplePass`: half-resolution AO ([`super::ao::HALF_FORMAT`]: AO and the shaded point of
//! each 2x2 block's nearest sample) to the full-resolution output, weighting the four samples
//! around each pixel by how close their points lie to the pixel's tangent plane, so that AO does
//! not bleed across silhouettes (see `glsl/upsample.frag`).

use super::ao::{AoInputs, NormalEncoding, SurfacePush, AO_FORMATS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{Descriptor, GraphicsDesc, Pipeline, PipelineSet, PushDescriptorLayout};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

/// The upsample pass: one full-screen triangle per frame at full resolution, its descriptors
/// pushed with each draw.
pub struct UpsamplePass {
    ctx: Arc<Context>,
    extent: vk::Extent2D,
    format: vk::Format,
    /// The multi-bounce albedo applied to the output, if any.
    albedo: Option<f32>,
    slots: usize,
    /// One pipeline per normal encoding, all created by `new`.
    pipelines: PipelineSet<NormalEncoding>,
    /// Depth, normal, half-resolution AO.
    descriptors: PushDescriptorLayout,
}

impl UpsamplePass {
    /// The pass for full-resolution targets of `extent` and `format` (one of [`AO_FORMATS`]),
    /// recorded into `slots` frame slots, applying the multi-bounce fit with `albedo` when given,
    /// with a pipeline for every normal encoding created through `cache` (null for none).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for another format or an albedo outside [0, 1];
    /// [`Error::Vulkan`] when creation fails.
    pub fn new(
        ctx: &Arc<Context>,
        extent: vk::Extent2D,
        format: vk::Format,
        slots: usize,
        albedo: Option<f32>,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        if let Some(albedo) = albedo {
            super::ao::check_albedo(albedo)?;
        }
        if !AO_FORMATS.contains(&format) {
            return Err(Error::InvalidArgument(format!(
                "AO output format {format:?} is not one of {AO_FORMATS:?}"
            )));
        }
        let descriptors = PushDescriptorLayout::new(
            ctx,
            "upsample",
            vk::ShaderStageFlags::FRAGMENT,
            &[vk::DescriptorType::COMBINED_IMAGE_SAMPLER; 3],
        )?;
        let mut this = Self {
            ctx: ctx.clone(),
            extent,
            format,
            albedo,
            slots: slots.max(1),
            pipelines: PipelineSet::default(),
            descriptors,
        };
        for encoding in NormalEncoding::ALL {
            this.pipeline_for(encoding, cache)?;
        }
        Ok(this)
    }

    fn pipeline_for(
        &mut self,
        encoding: NormalEncoding,
        cache: vk::PipelineCache,
    ) -> Result<&Pipeline> {
        let (ctx, format, layout) = (&self.ctx, self.format, self.descriptors.layout());
        let albedo = self.albedo.unwrap_or(-1.0).to_bits();
        self.pipelines.get_or_create(encoding, || {
            Pipeline::graphics_specialized(
                ctx,
                &GraphicsDesc {
                    name: "ao upsample",
                    vertex: shaders::AO_VERT,
                    fragment: shaders::UPSAMPLE_FRAG,
                    color_formats: &[format],
                    set_layouts: &[layout],
                    push_constant_size: std::mem::size_of::<SurfacePush>() as u32,
                    cache,
                    ..Default::default()
                },
                &[encoding.constant(), albedo],
            )
        })
    }

    /// Records the upsample of `half` (the AO pass's half-resolution output, sampled in
    /// SHADER_READ_ONLY_OPTIMAL after the caller's barrier) into `target` (full resolution,
    /// COLOR_ATTACHMENT_OPTIMAL); the host's images as for the AO pass.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        half: vk::ImageView,
        target: vk::ImageView,
    ) -> Result<()> {
        if slot >= self.slots {
            return Err(Error::InvalidArgument(format!(
                "frame slot {slot} out of range"
            )));
        }
        let descriptors = [
            Descriptor::SampledImage(inputs.depth, inputs.depth_layout),
            Descriptor::SampledImage(inputs.normal, inputs.normal_layout),
            Descriptor::SampledImage(half, vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL),
        ];
        let push = SurfacePush::new(grid, inputs)?;
        let pipeline = self
            .pipelines
            .get(inputs.normal_encoding)
            .ok_or_else(|| Error::InvalidArgument("upsample pipeline not prepared".into()))?;
        pipeline.draw_fullscreen_with(cmd, &[target], self.extent, &[], &descriptors, &push);
        Ok(())
    }
}
