//! The AO methods a renderer can run over the same G-buffer, and the plumbing the screen-space
//! baselines share (`ssao`, `gtao` and its denoiser `gtao_denoise`): a full-screen pass reading
//! depth and normal (and, for the denoiser, its own inputs), with its quality parameters as
//! specialization constants and the camera in its push block.

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::shaders;
use crate::tooling::baselines::gtao::GtaoParams;
use crate::tooling::baselines::gtao_denoise::GtaoDenoise;
use crate::tooling::baselines::ssao::SsaoParams;
use crate::tooling::camera::Camera;
use crate::vk::pipeline::{
    specialization_constants, DescriptorSet, GraphicsDesc, Pipeline, Specialization,
};
use crate::vk::resources::Image;
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

pub mod gtao;
pub mod gtao_denoise;
pub mod ssao;

/// Which AO estimator the renderer's AO stage runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// The slicemap's tangent sphere (voxelize, repack, AO): the crate's method.
    Volumetric,
    /// Normal-oriented hemisphere SSAO over the depth buffer.
    Ssao(SsaoParams),
    /// Horizon-based ground-truth AO over the depth buffer.
    Gtao(GtaoParams),
}

impl Method {
    /// Lower-case name ("volumetric", "ssao" or "gtao"), as the CLI output and report.csv print it.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Volumetric => "volumetric",
            Method::Ssao(_) => "ssao",
            Method::Gtao(_) => "gtao",
        }
    }

    /// Whether the method reads the slicemap (and so needs the voxelize and repack passes).
    pub fn uses_slicemap(&self) -> bool {
        matches!(self, Method::Volumetric)
    }

    /// Checks the method's quality parameters (always `Ok` for the volumetric method);
    /// returns [`Error::InvalidArgument`] when one is out of range.
    pub fn validate(&self) -> Result<()> {
        match self {
            Method::Volumetric => Ok(()),
            Method::Ssao(p) => p.validate(),
            Method::Gtao(p) => p.validate(),
        }
    }
}

/// Checks a quality parameter: the shaders unroll loops over it, so it is kept to a range a
/// pipeline compiles in reasonable time.
pub(crate) fn check_range(name: &str, value: u32, max: u32) -> Result<()> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(Error::InvalidArgument(format!(
            "{name} must be between 1 and {max}, got {value}"
        )))
    }
}

/// The effect radius of the screen-space methods, in units of the tangent-sphere radius R:
/// the ray-traced reference's maximum distance (2R), the ground truth they are tuned against.
pub const SCREEN_SPACE_RADIUS_IN_R: f64 = 2.0;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    view_from_world: [[f32; 4]; 3],
    /// x and y scales to NDC (perspective: f / aspect, f at view distance 1; orthographic:
    /// 2 / width, 2 / height), near plane, effect radius.
    projection: [f32; 4],
    /// 1 when orthographic, else 0; the far plane (orthographic only); unused; unused.
    depth_model: [f32; 4],
}

specialization_constants! {
    /// `glsl/tooling/ssao.frag`'s specialization constants.
    struct SsaoConstants {
        samples: i32 = 0,
    }
}

specialization_constants! {
    /// `glsl/tooling/gtao.frag`'s specialization constants.
    struct GtaoConstants {
        slices: i32 = 0,
        steps: i32 = 1,
    }
}

/// A full-screen pass over depth and normal (bindings 0 and 1) and any further images
/// (bindings 2 on), all sampled in SHADER_READ_ONLY_OPTIMAL, that writes one channel into a
/// UNORM colour attachment (AO in the volumetric pass's format, or the denoiser's edges).
pub struct ScreenSpacePass {
    pipeline: Pipeline,
    set: DescriptorSet,
}

impl ScreenSpacePass {
    /// `fragment_constants`: the shader's specialization constants; `inputs`: what bindings 2
    /// on sample; `format`: the target's.
    pub(crate) fn new(
        ctx: &Arc<Context>,
        name: &str,
        (fragment, fragment_constants): (&[u8], Specialization),
        (depth, normal): (&Image, &Image),
        inputs: &[&Image],
        format: vk::Format,
    ) -> Result<Self> {
        let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
        let images: Vec<&Image> = [depth, normal]
            .into_iter()
            .chain(inputs.iter().copied())
            .collect();
        let types = vec![sampled; images.len()];
        let mut set = DescriptorSet::new(ctx, name, vk::ShaderStageFlags::FRAGMENT, &types)?;
        let layout = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        for (binding, image) in images.iter().enumerate() {
            set.write_image(binding as u32, sampled, image.view(), layout);
        }
        let pipeline = Pipeline::graphics_specialized(
            ctx,
            &GraphicsDesc {
                name,
                vertex: shaders::AO_VERT,
                fragment,
                vertex_stride: 0,
                attributes: &[],
                color_formats: &[format],
                depth_format: None,
                logic_op: None,
                set_layouts: &[set.layout()],
                push_constant_size: std::mem::size_of::<Push>() as u32,
                ..Default::default()
            },
            &fragment_constants,
        )?;
        Ok(Self { pipeline, set })
    }

    /// Records the pass into `target` (writable as a colour attachment: the caller's barrier).
    /// `bounds` is the scene's box (it sets the G-buffer's near and far planes, see
    /// [`Camera::projection_for`]); `radius` the effect radius.
    pub(crate) fn record(
        &self,
        cmd: vk::CommandBuffer,
        target: &Image,
        camera: &Camera,
        bounds: &Aabb,
        radius: f64,
    ) {
        let view = camera.view();
        let row = |r: usize| {
            let v = view.row(r);
            [v.x as f32, v.y as f32, v.z as f32, 0.0]
        };
        let aspect = target.extent().width as f64 / target.extent().height as f64;
        // The projection's own x and y scales: the G-buffer's matrix, read back.
        let projection = camera.projection_for(aspect, bounds, true);
        let (sx, sy) = (projection.x_axis.x, -projection.y_axis.y);
        let near = camera.near_plane(bounds);
        let depth_model = match camera.ortho_height {
            Some(_) => [1.0, camera.far_plane(bounds) as f32, 0.0, 0.0],
            None => [0.0; 4],
        };
        let push = Push {
            view_from_world: [row(0), row(1), row(2)],
            projection: [sx as f32, sy as f32, near as f32, radius as f32],
            depth_model,
        };
        self.pipeline.draw_fullscreen(
            cmd,
            target.view(),
            target.extent(),
            &[self.set.set()],
            &push,
        );
    }
}

/// The screen-space pass a renderer holds when its method is not volumetric.
pub enum ScreenSpace {
    /// SSAO's pass, specialized on its sample count.
    Ssao(ScreenSpacePass),
    /// GTAO's main pass, specialized on its slice and step counts, and its denoiser when on
    /// (boxed: it holds two passes and two images).
    Gtao(ScreenSpacePass, Option<Box<GtaoDenoise>>),
}

impl ScreenSpace {
    /// The pass for `method` over (depth, normal) into targets of `format`, or `None` for the
    /// volumetric method.
    pub fn new(
        ctx: &Arc<Context>,
        method: &Method,
        gbuffer: (&Image, &Image),
        format: vk::Format,
    ) -> Result<Option<Self>> {
        method.validate()?;
        Ok(match method {
            Method::Volumetric => None,
            Method::Ssao(p) => Some(ScreenSpace::Ssao(ScreenSpacePass::new(
                ctx,
                "ssao",
                (
                    shaders::SSAO_FRAG,
                    Specialization::of(&SsaoConstants {
                        samples: p.samples as i32,
                    }),
                ),
                gbuffer,
                &[],
                format,
            )?)),
            Method::Gtao(p) => {
                let main = ScreenSpacePass::new(
                    ctx,
                    "gtao",
                    (
                        shaders::GTAO_FRAG,
                        Specialization::of(&GtaoConstants {
                            slices: p.slices as i32,
                            steps: p.steps as i32,
                        }),
                    ),
                    gbuffer,
                    &[],
                    format,
                )?;
                let denoise = match p.denoise_passes {
                    0 => None,
                    _ => Some(Box::new(GtaoDenoise::new(ctx, gbuffer, format)?)),
                };
                Some(ScreenSpace::Gtao(main, denoise))
            }
        })
    }

    /// The method's main full-screen pass, and the denoiser that follows it (GTAO's, when on).
    pub fn passes(&mut self) -> (&ScreenSpacePass, Option<&mut GtaoDenoise>) {
        match self {
            ScreenSpace::Ssao(p) => (p, None),
            ScreenSpace::Gtao(p, denoise) => (p, denoise.as_deref_mut()),
        }
    }
}
