//! `UpsamplePass`: half-resolution AO ([`super::ao::HALF_FORMAT`]: AO and the tangent plane of
//! each 2x2 block's nearest sample) to the full-resolution output, weighting the four samples
//! around each pixel by how close the pixel's point lies to their planes, so that AO does not
//! bleed across silhouettes (see `glsl/upsample.comp`). A compute pass, one invocation per
//! 4x4 output pixels: it writes its target as a storage image.

use super::ao::{AoInputs, SurfacePush, AO_FORMATS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{Descriptor, Pipeline, PushDescriptorLayout};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

/// Invocations of a workgroup along x and y (`glsl/upsample.comp`).
const GROUP: u32 = 8;

/// The upsample pass: one dispatch per frame over the full-resolution target, its descriptors
/// pushed with each dispatch.
pub struct UpsamplePass {
    ctx: Arc<Context>,
    extent: vk::Extent2D,
    slots: usize,
    pipeline: Pipeline,
    /// Depth, half-resolution AO, the target (storage image): the layout the pipeline's was
    /// made from, kept as long as the pipeline.
    _descriptors: PushDescriptorLayout,
}

impl UpsamplePass {
    /// The pass for full-resolution targets of `extent` and `format` (one of [`AO_FORMATS`]),
    /// recorded into `slots` frame slots, applying the multi-bounce fit with `albedo` when given,
    /// its pipeline created through `cache` (null for none).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for another format or an albedo outside [0, 1];
    /// [`Error::Unsupported`] when the device cannot use `format` as a storage image;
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
        let storage = vk::FormatFeatureFlags::STORAGE_IMAGE;
        if !ctx.optimal_format_features(format).contains(storage) {
            return Err(Error::Unsupported(format!(
                "half-resolution AO writes {format:?} as a storage image, which this device cannot"
            )));
        }
        let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
        let descriptors = PushDescriptorLayout::new(
            ctx,
            "upsample",
            vk::ShaderStageFlags::COMPUTE,
            &[sampled, sampled, vk::DescriptorType::STORAGE_IMAGE],
        )?;
        let pipeline = Pipeline::compute_cached(
            ctx,
            "ao upsample",
            shaders::UPSAMPLE_COMP[usize::from(format == vk::Format::R16_UNORM)],
            &[descriptors.layout()],
            std::mem::size_of::<SurfacePush>() as u32,
            &[albedo.unwrap_or(-1.0).to_bits()],
            cache,
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            extent,
            slots: slots.max(1),
            pipeline,
            _descriptors: descriptors,
        })
    }

    /// Records the upsample of `half` (the AO pass's half-resolution output, sampled by the
    /// compute stage in SHADER_READ_ONLY_OPTIMAL after the caller's barrier) into `target`
    /// (full resolution, a storage image in GENERAL, writable by the compute stage); the host's
    /// depth image as for the AO pass, its writes also visible to compute-shader reads.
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
            Descriptor::SampledImage(half, vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL),
            Descriptor::StorageImage(target),
        ];
        let push = SurfacePush::new(grid, inputs)?;
        let pipeline = &self.pipeline;
        pipeline.bind(cmd, &[]);
        pipeline.push_descriptors(cmd, &descriptors);
        pipeline.push(cmd, &push);
        // Invocation r writes pixels 4r - 1 .. 4r + 2, r = 0 .. full size / 4.
        let groups = |full: u32| (full / 4 + 1).div_ceil(GROUP);
        unsafe {
            self.ctx.device.cmd_dispatch(
                cmd,
                groups(self.extent.width),
                groups(self.extent.height),
                1,
            )
        };
        Ok(())
    }
}
