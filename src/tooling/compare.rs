//! The AO pass's cost against the screen-space baselines in one run: every configuration is
//! built on one context and rendered frame by frame in turn, so that each round's ratios
//! compare frames taken at the same moment (lavapipe's times drift with the machine's load;
//! their ratios much less).

use crate::error::Result;
use crate::module::{self, Pass};
use crate::tooling::baselines::gtao::GtaoParams;
use crate::tooling::baselines::ssao::SsaoParams;
use crate::tooling::host::{HostOptions, Settings, SlicemapAo, WARM_UP_FRAMES};
use crate::tooling::{Camera, Method, Scene};
use crate::vk::Context;
use std::sync::Arc;

/// One configuration of a comparison.
#[derive(Debug, Clone, Copy)]
pub struct Config {
    /// The method.
    pub method: Method,
    /// The module's layout and AO scale (volumetric only).
    pub options: HostOptions,
}

impl Config {
    /// "volumetric bricks4x2", "volumetric bricks4x2 half", "volumetric bricks4x2 bent",
    /// "gtao 3x3", ...
    pub fn label(&self) -> String {
        match self.method {
            Method::Volumetric => format!(
                "volumetric {}{}{}",
                self.options.layout.name(),
                if self.options.ao_scale == crate::AoScale::Half {
                    " half"
                } else {
                    ""
                },
                if self.options.bent_normal_format.is_some() {
                    " bent"
                } else {
                    ""
                }
            ),
            Method::Ssao(p) => format!("ssao {}", p.samples),
            Method::Gtao(p) => format!("gtao {}x{}", p.slices, p.steps),
        }
    }

    /// The baselines: GTAO 3x3 (the reference of every ratio) and SSAO 16.
    pub fn baselines() -> [Config; 2] {
        let options = HostOptions::default();
        [
            Config {
                method: Method::Gtao(GtaoParams::default()),
                options,
            },
            Config {
                method: Method::Ssao(SsaoParams::default()),
                options,
            },
        ]
    }
}

/// What one configuration measured over the rounds.
#[derive(Debug, Clone)]
pub struct Measured {
    /// The configuration.
    pub config: Config,
    /// AO pass (plus upsample) milliseconds per round.
    pub ms: Vec<f64>,
    /// The upsample's share, per round (0 at full resolution).
    pub upsample_ms: Vec<f64>,
    /// Mean slicemap loads per shaded pixel (volumetric only).
    pub loads_per_pixel: Option<f64>,
}

fn median(v: &[f64]) -> f64 {
    module::median(v).unwrap_or(0.0)
}

impl Measured {
    /// Median AO (+ upsample) milliseconds.
    pub fn median_ms(&self) -> f64 {
        median(&self.ms)
    }

    /// Median upsample milliseconds.
    pub fn median_upsample_ms(&self) -> f64 {
        median(&self.upsample_ms)
    }

    /// Median over rounds of this configuration's ms over `reference`'s ms of the same round.
    pub fn ratio_to(&self, reference: &Measured) -> f64 {
        let r: Vec<f64> = self
            .ms
            .iter()
            .zip(&reference.ms)
            .map(|(a, b)| a / b)
            .collect();
        median(&r)
    }
}

/// Renders `configs` in turn for `rounds` rounds (after warm-up frames) on `scene` from
/// `camera`; the first configuration is the reference of the ratios.
pub fn run(
    ctx: &Arc<Context>,
    scene: &Scene,
    camera: &Camera,
    settings: Settings,
    configs: &[Config],
    rounds: u32,
) -> Result<Vec<Measured>> {
    let mut renderers = Vec::new();
    let mut measured = Vec::new();
    for c in configs {
        // Loads are counted for the volumetric method, except with bent normals (the
        // instrumented variant writes none; their loads are the plain pass's).
        let count = c.method.uses_slicemap() && c.options.bent_normal_format.is_none();
        let options = HostOptions {
            count_loads: count,
            ..c.options
        };
        let mut r = SlicemapAo::with_method_and_options(ctx, scene, settings, c.method, options)?;
        for _ in 0..WARM_UP_FRAMES {
            r.render(camera)?;
        }
        let loads_per_pixel = if count {
            Some(r.count_loads(camera)?.0.per_pixel())
        } else {
            None
        };
        renderers.push(r);
        measured.push(Measured {
            config: *c,
            ms: Vec::new(),
            upsample_ms: Vec::new(),
            loads_per_pixel,
        });
    }
    for _ in 0..rounds.max(1) {
        for (r, m) in renderers.iter_mut().zip(&mut measured) {
            let (_, t) = r.render(camera)?;
            m.ms.push(t.ms(Pass::Ao) + t.ms(Pass::Upsample));
            m.upsample_ms.push(t.ms(Pass::Upsample));
        }
    }
    Ok(measured)
}
