//! The open-world measurement: one view of a large scene rendered with the volumetric
//! method (cascaded when the scene needs it) and the screen-space baselines, each scored with
//! [`open_world_error_against`] against the sparse exact reference ([`sparse_exact_with`]) or
//! the ray-traced one ([`ray_traced_view`]). The scene's objects are static for the volumetric
//! method (cached, as a level's are).

use crate::error::Result;
use crate::module::{Motion, Pass, PassTimings};
use crate::tooling::camera::Camera;
use crate::tooling::host::{HostOptions, Settings, SlicemapAo, WARM_UP_FRAMES};
use crate::tooling::reference::sparse::{
    open_world_error_against, ray_traced_view, sparse_exact_with, OpenWorldError, SparseOptions,
};
use crate::tooling::scene::Scene;
use crate::tooling::Method;
use crate::vk::Context;
use crate::{Estimator, SliceGrid};
use std::sync::Arc;

/// One method's result on one view.
#[derive(Debug, Clone)]
pub struct OpenWorldRow {
    /// The method ("volumetric", "gtao", "ssao").
    pub method: &'static str,
    /// The errors against the view's reference.
    pub error: OpenWorldError,
    /// Median per-pass timings over the timed frames.
    pub timings: PassTimings,
    /// Slicemap GPU memory (0 for screen-space methods).
    pub memory_bytes: u64,
    /// The slicemap levels' windows (empty for screen-space methods).
    pub levels: Vec<SliceGrid>,
    /// Per level, the world range along the depth axis of what the last frame saw within its
    /// columns (see [`AoModule::seen_depth_ranges`](crate::AoModule::seen_depth_ranges)).
    pub seen: Vec<Option<(f64, f64)>>,
}

impl OpenWorldRow {
    /// The method's own passes, ms: voxelize, repack and AO for the volumetric method; the AO
    /// pass and its denoiser for a screen-space one (the G-buffer is the host's).
    pub fn method_ms(&self) -> f64 {
        [
            Pass::Voxelize,
            Pass::Repack,
            Pass::Ao,
            Pass::Upsample,
            Pass::Denoise,
            Pass::ViewRange,
        ]
        .iter()
        .map(|p| self.timings.ms(*p))
        .sum()
    }
}

/// What an open-world view is scored against.
#[derive(Debug, Clone)]
pub enum OpenWorldReference {
    /// The tangent sphere's exact empty fraction, the sphere estimator's quantity (the sparse
    /// exact reference, [`sparse_exact_with`]).
    Exact(SparseOptions),
    /// Ray-traced AO, cosine-weighted visibility within 2R from `rays` directions a pixel: the
    /// cosine estimator's quantity, what people mean by AO ([`ray_traced_view`]).
    RayTraced {
        /// Directions a pixel.
        rays: u32,
        /// Show a progress bar on stderr.
        progress: bool,
    },
}

impl OpenWorldReference {
    /// The reference of `estimator`'s quantity: exact for the sphere (with `exact`'s options),
    /// ray-traced at `rays` a pixel for the cosine estimator (with `exact`'s progress bar).
    pub fn for_estimator(estimator: Estimator, exact: SparseOptions, rays: u32) -> Self {
        match estimator {
            Estimator::Sphere => Self::Exact(exact),
            Estimator::Cosine { .. } => Self::RayTraced {
                rays,
                progress: exact.progress,
            },
        }
    }

    /// What it is, for a table's caption: "the sparse exact reference at 16 columns per R",
    /// "ray-traced AO (cosine-weighted within 2R) at 256 rays a pixel".
    pub fn describe(&self) -> String {
        match self {
            Self::Exact(o) => format!(
                "the sparse exact reference at {} columns per R",
                o.columns_per_radius
            ),
            Self::RayTraced { rays, .. } => {
                format!("ray-traced AO (cosine-weighted within 2R) at {rays} rays a pixel")
            }
        }
    }

    /// "exact" or "ray-traced".
    pub fn name(&self) -> &'static str {
        match self {
            Self::Exact(_) => "exact",
            Self::RayTraced { .. } => "ray-traced",
        }
    }
}

/// Rays a pixel of the ray-traced reference (as the built-in scenes' scores trace it).
pub const RAY_TRACED_RAYS: u32 = 256;

/// Renders `camera`'s view of `scene` with each of `methods` (`frames` timed frames after the
/// warm-up; the volumetric method with `options`) and scores each against `reference`,
/// computed once.
///
/// # Errors
/// What rendering or the reference returns.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    settings: Settings,
    methods: &[Method],
    options: HostOptions,
    frames: u32,
    reference: &OpenWorldReference,
) -> Result<Vec<OpenWorldRow>> {
    let (w, h, r) = (settings.width, settings.height, settings.radius);
    let (surface, values, silhouette) = match reference {
        OpenWorldReference::Exact(options) => {
            let exact = sparse_exact_with(scene, camera, w, h, r, options)?;
            (exact.surface, exact.exact, exact.silhouette)
        }
        OpenWorldReference::RayTraced { rays, progress } => {
            let traced = ray_traced_view(scene, camera, w, h, r, *rays, *progress)?;
            (traced.surface, traced.ray_traced, traced.silhouette)
        }
    };
    let mut rows = Vec::new();
    for method in methods {
        // A level is static: its objects are cached, so the timed frames of a still camera
        // show the AO pass's cost (a moving camera's voxelization: `animate --camera-step`).
        let mut r = if method.uses_slicemap() {
            SlicemapAo::with_options(ctx, scene, settings, |_| Motion::Static, options)?
        } else {
            SlicemapAo::with_method_and_options(ctx, scene, settings, *method, options)?
        };
        let mut timed = Vec::new();
        let mut ao = Vec::new();
        for f in 0..WARM_UP_FRAMES + frames.max(1) {
            let (a, t) = r.render(camera)?;
            if f >= WARM_UP_FRAMES {
                timed.push(t);
                ao = a;
            }
        }
        let volumetric = method.uses_slicemap();
        rows.push(OpenWorldRow {
            method: method.name(),
            error: open_world_error_against(
                &ao,
                &surface,
                &silhouette,
                &values,
                camera.eye,
                settings.radius,
            ),
            timings: PassTimings::median(&timed),
            memory_bytes: if volumetric {
                r.module().slicemap_bytes()
            } else {
                0
            },
            levels: if volumetric {
                r.module().level_grids()
            } else {
                Vec::new()
            },
            seen: if volumetric {
                r.module().seen_depth_ranges()
            } else {
                Vec::new()
            },
        });
    }
    Ok(rows)
}
