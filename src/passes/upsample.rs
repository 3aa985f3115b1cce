//! `UpsamplePass`: the AO pass's samples ([`super::ao::SAMPLE_FORMAT`]: AO and the tangent plane
//! of each sample) to the full-resolution output, weighting the samples around each pixel by
//! how close the pixel's point lies to their planes, so that AO does not bleed across
//! silhouettes (see `glsl/upsample.comp`). At scale 2 it upsamples half-resolution AO (the four
//! samples around each pixel, weighted bilinearly, or alike for the cosine estimator's
//! interleaved directions; one invocation per 4x4 pixels); at scale 1 it resolves the cosine
//! estimator's interleaved directions (the 5x5 samples around each pixel, one invocation per
//! 4x4 pixels). A compute pass: it writes its target as a storage image.

use super::ao::{SurfacePush, AO_FORMATS};
use crate::desc::AoInputs;
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{
    specialization_constants, Descriptor, Pipeline, PushDescriptorLayout, Specialization,
};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

specialization_constants! {
    /// `glsl/upsample.comp`'s specialization constants.
    struct UpsampleConstants {
        /// The multi-bounce albedo, negative for none.
        albedo: f32 = 0,
        /// Output pixels per sample along each axis.
        scale: i32 = 1,
        /// The samples march interleaved subsets of the cosine estimator's directions.
        interleaved: i32 = 2,
        /// The resolve's reach in the samples' voxels (R).
        resolve_reach: f32 = 3,
    }
}

/// Invocations of a workgroup along x and y (`glsl/upsample.comp`).
const GROUP: u32 = 8;

/// Pixels along each axis that one resolve invocation writes. Must match `RESOLVE_BLOCK` in
/// `glsl/upsample.comp`.
const RESOLVE_BLOCK: u32 = 4;

/// The upsample pass: one dispatch per frame over the full-resolution target, its descriptors
/// pushed with each dispatch.
pub struct UpsamplePass {
    ctx: Arc<Context>,
    extent: vk::Extent2D,
    scale: u32,
    slots: usize,
    /// Shared with the pass of another size ([`Self::resized`]).
    pipeline: Arc<Pipeline>,
    /// Depth, the samples, the target (storage image): the layout the pipeline's was
    /// made from, kept as long as the pipeline.
    _descriptors: Arc<PushDescriptorLayout>,
}

impl UpsamplePass {
    /// The pass for full-resolution targets of `extent` and `format` (one of [`AO_FORMATS`])
    /// from samples at 1 / `scale` resolution (2: upsample; 1: resolve), resolving interleaved
    /// direction subsets when `interleaved` (always at scale 1) over `voxels_per_radius` (of
    /// the grid, or of cascade level 0), recorded into `slots` frame slots, applying the
    /// multi-bounce fit with `albedo` when given, its pipeline created through `cache` (null
    /// for none).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for another format, a scale other than 1 or 2 or an albedo
    /// outside [0, 1];
    /// [`Error::Unsupported`] when the device cannot use `format` as a storage image;
    /// [`Error::Vulkan`] when creation fails.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &Arc<Context>,
        extent: vk::Extent2D,
        format: vk::Format,
        scale: u32,
        interleaved: bool,
        voxels_per_radius: f32,
        slots: usize,
        albedo: Option<f32>,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        if !(scale == 1 || scale == 2) {
            return Err(Error::InvalidArgument(format!(
                "samples at 1/{scale} resolution: the pass upsamples from 1/2 or resolves at 1"
            )));
        }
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
                "half-resolution AO and the cosine estimator write {format:?} as a storage image, which this device cannot"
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
            &Specialization::of(&UpsampleConstants {
                albedo: albedo.unwrap_or(-1.0),
                scale: scale as i32,
                interleaved: interleaved as i32,
                resolve_reach: voxels_per_radius,
            }),
            cache,
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            extent,
            scale,
            slots: slots.max(1),
            pipeline: Arc::new(pipeline),
            _descriptors: Arc::new(descriptors),
        })
    }

    /// The pass for targets of another `extent`, sharing this one's pipeline.
    pub fn resized(&self, extent: vk::Extent2D) -> Self {
        Self {
            ctx: self.ctx.clone(),
            extent,
            scale: self.scale,
            slots: self.slots,
            pipeline: self.pipeline.clone(),
            _descriptors: self._descriptors.clone(),
        }
    }

    /// Records the upsample (or resolve) of `samples` (the AO pass's output, sampled by the
    /// compute stage in SHADER_READ_ONLY_OPTIMAL after the caller's barrier) into `target`
    /// (full resolution, a storage image in GENERAL, writable by the compute stage); the host's
    /// depth image as for the AO pass, its writes also visible to compute-shader reads.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        samples: vk::ImageView,
        target: vk::ImageView,
    ) -> Result<()> {
        if slot >= self.slots {
            return Err(Error::InvalidArgument(format!(
                "frame slot {slot} out of range"
            )));
        }
        let descriptors = [
            Descriptor::SampledImage(inputs.depth, inputs.depth_layout),
            Descriptor::SampledImage(samples, vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL),
            Descriptor::StorageImage(target),
        ];
        let push = SurfacePush::new(grid, inputs)?;
        let pipeline = &self.pipeline;
        pipeline.bind(cmd, &[]);
        pipeline.push_descriptors(cmd, &descriptors);
        pipeline.push(cmd, &push);
        // Upsample: invocation r writes pixels 4r - 1 .. 4r + 2, r = 0 .. full size / 4.
        // Resolve: pixels B r .. B r + B - 1 (B = RESOLVE_BLOCK).
        let scale = self.scale;
        let groups = move |full: u32| match scale {
            2 => (full / 4 + 1).div_ceil(GROUP),
            _ => full.div_ceil(RESOLVE_BLOCK).div_ceil(GROUP),
        };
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
