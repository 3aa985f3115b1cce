//! XeGTAO's spatial denoiser after GTAO's main pass (`XeGTAO_Denoise`, one pass: the High
//! preset's): two full-screen draws timed together as [`crate::module::Pass::Denoise`], the
//! depth edges (`glsl/tooling/gtao_denoise_edges.frag`, in XeGTAO part of its main pass) and the
//! edge-weighted 3 x 3 filter (`glsl/tooling/gtao_denoise.frag`). The main pass then draws into
//! this pass's own image and the filter into the AO target.

use crate::bounds::Aabb;
use crate::error::Result;
use crate::shaders;
use crate::tooling::baselines::ScreenSpacePass;
use crate::tooling::camera::Camera;
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::Specialization;
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

/// The edges format: four 2-bit edges in one byte, as XeGTAO packs them.
const EDGES_FORMAT: vk::Format = vk::Format::R8_UNORM;

/// The denoiser of one GTAO renderer: its two draws and their intermediate images.
pub struct GtaoDenoise {
    edges_pass: ScreenSpacePass,
    filter: ScreenSpacePass,
    /// GTAO's main pass output, the filter's input (the AO target's format).
    raw: Image,
    /// Packed depth edges.
    edges: Image,
    /// Last access of `raw` and `edges`, which go through the same states.
    access: Access,
    ctx: Arc<Context>,
}

impl GtaoDenoise {
    /// The denoiser over the G-buffer (depth, normal), into targets of `format`.
    pub fn new(ctx: &Arc<Context>, gbuffer: (&Image, &Image), format: vk::Format) -> Result<Self> {
        let image = |name, format| {
            Image::new(
                ctx,
                &ImageDesc::single(
                    name,
                    format,
                    gbuffer.0.extent(),
                    vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
                ),
            )
        };
        let raw = image("gtao raw AO", format)?;
        let edges = image("gtao denoise edges", EDGES_FORMAT)?;
        let edges_pass = ScreenSpacePass::new(
            ctx,
            "gtao denoise edges",
            (shaders::GTAO_DENOISE_EDGES_FRAG, Specialization::none()),
            gbuffer,
            &[],
            EDGES_FORMAT,
        )?;
        let filter = ScreenSpacePass::new(
            ctx,
            "gtao denoise",
            (shaders::GTAO_DENOISE_FRAG, Specialization::none()),
            gbuffer,
            &[&edges, &raw],
            format,
        )?;
        Ok(Self {
            edges_pass,
            filter,
            raw,
            edges,
            access: Access::Nothing,
            ctx: ctx.clone(),
        })
    }

    fn transition(&mut self, cmd: vk::CommandBuffer, next: Access, discard: bool) {
        let b = |i: &Image| barrier::image(i.handle(), i.range(), self.access, next, discard);
        barrier::record(&self.ctx.device, cmd, &[b(&self.raw), b(&self.edges)], &[]);
        self.access = next;
    }

    /// The image GTAO's main pass draws into instead of the AO target. Records the barrier
    /// that lets it (and the edges) be rewritten.
    pub(crate) fn record_raw_target(&mut self, cmd: vk::CommandBuffer) -> &Image {
        // The last frame's filter has read both images before they are rewritten.
        self.transition(cmd, Access::ColorAttachmentWrite, true);
        &self.raw
    }

    /// Records the edges and the filter into `target` (writable as a colour attachment: the
    /// caller's barrier), once the main pass has drawn into [`Self::record_raw_target`]'s
    /// image; the arguments are the main pass's.
    pub(crate) fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        target: &Image,
        camera: &Camera,
        bounds: &Aabb,
        radius: f64,
    ) {
        self.edges_pass
            .record(cmd, &self.edges, camera, bounds, radius);
        // The main pass's AO and the edges are written before the filter samples them.
        self.transition(cmd, Access::FragmentSampledRead, false);
        self.filter.record(cmd, target, camera, bounds, radius);
    }
}
