//! `UpsamplePass`: half-resolution AO ([`super::ao::HALF_FORMAT`]: AO and the shaded point of
//! each 2x2 block's nearest sample) to the full-resolution output, weighting the four samples
//! around each pixel by how close their points lie to the pixel's tangent plane, so that AO does
//! not bleed across silhouettes (see `glsl/upsample.frag`).

use super::ao::{AoInputs, NormalEncoding, SurfacePush, AO_FORMATS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{DescriptorSet, GraphicsDesc, Pipeline, PipelineSet};
use crate::vk::Context;
use ash::vk;
use std::cell::Cell;
use std::sync::Arc;

/// The views and layouts a slot's descriptor set was last written with.
type Written = Cell<Option<([vk::ImageView; 3], [vk::ImageLayout; 2])>>;

/// The upsample pass: one full-screen triangle per frame at full resolution, one descriptor set
/// per frame slot.
pub struct UpsamplePass {
    ctx: Arc<Context>,
    extent: vk::Extent2D,
    format: vk::Format,
    /// The multi-bounce albedo applied to the output, if any.
    albedo: Option<f32>,
    /// One pipeline per normal encoding.
    pipelines: PipelineSet<NormalEncoding>,
    sets: DescriptorSet,
    written: Vec<Written>,
}

impl UpsamplePass {
    /// The pass for full-resolution targets of `extent` and `format` (one of [`AO_FORMATS`]),
    /// with `slots` descriptor sets, applying the multi-bounce fit with `albedo` when given.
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
    ) -> Result<Self> {
        if let Some(albedo) = albedo {
            super::ao::check_albedo(albedo)?;
        }
        if !AO_FORMATS.contains(&format) {
            return Err(Error::InvalidArgument(format!(
                "AO output format {format:?} is not one of {AO_FORMATS:?}"
            )));
        }
        let slots = slots.max(1);
        let sets = DescriptorSet::with_count(
            ctx,
            "upsample slot",
            vk::ShaderStageFlags::FRAGMENT,
            &[vk::DescriptorType::COMBINED_IMAGE_SAMPLER; 3],
            slots as u32,
        )?;
        let mut this = Self {
            ctx: ctx.clone(),
            extent,
            format,
            albedo,
            pipelines: PipelineSet::default(),
            sets,
            written: (0..slots).map(|_| Cell::new(None)).collect(),
        };
        this.pipeline_for(NormalEncoding::Xyz)?;
        Ok(this)
    }

    fn pipeline_for(&mut self, encoding: NormalEncoding) -> Result<&Pipeline> {
        let (ctx, format, layout) = (&self.ctx, self.format, self.sets.layout);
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
        let written = self
            .written
            .get(slot)
            .ok_or_else(|| Error::InvalidArgument(format!("frame slot {slot} out of range")))?;
        let key = (
            [inputs.depth, inputs.normal, half],
            [inputs.depth_layout, inputs.normal_layout],
        );
        if written.get() != Some(key) {
            let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
            let set = &self.sets;
            set.write_image_at(slot, 0, sampled, inputs.depth, inputs.depth_layout);
            set.write_image_at(slot, 1, sampled, inputs.normal, inputs.normal_layout);
            set.write_image_at(
                slot,
                2,
                sampled,
                half,
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            written.set(Some(key));
        }
        let push = SurfacePush::new(grid, inputs)?;
        let (set, extent) = (self.sets.sets[slot], self.extent);
        let pipeline = self.pipeline_for(inputs.normal_encoding)?;
        pipeline.draw_fullscreen(cmd, target, extent, &[set], &push);
        Ok(())
    }
}
