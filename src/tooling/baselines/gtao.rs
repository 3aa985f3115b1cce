//! GTAO (Jimenez et al. 2016, "Practical Realtime Strategies for Accurate Indirect
//! Occlusion"), the horizon-based screen-space baseline, following Intel's XeGTAO main pass
//! (see `glsl/gtao.frag`). Recorded through [`crate::tooling::baselines::ScreenSpacePass`].

use crate::error::{Error, Result};
use crate::tooling::baselines::check_range;

/// GTAO's quality parameters: cost is slices x steps x 2 depth samples per pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GtaoParams {
    /// Screen-space directions (each a slice through the hemisphere).
    pub slices: u32,
    /// Depth samples per side of each slice.
    pub steps: u32,
    /// Passes of XeGTAO's spatial denoiser after the main pass: 0 (off) or 1 (see
    /// [`crate::tooling::baselines::gtao_denoise`]).
    pub denoise_passes: u32,
}

impl Default for GtaoParams {
    /// XeGTAO's "high" preset: 3 slices, 3 steps per side, one denoise pass.
    fn default() -> Self {
        Self {
            slices: 3,
            steps: 3,
            denoise_passes: 1,
        }
    }
}

impl GtaoParams {
    /// Largest accepted `slices`: the shader unrolls its loop over slices.
    pub const MAX_SLICES: u32 = 32;
    /// Largest accepted `steps`: the shader unrolls its loop over steps.
    pub const MAX_STEPS: u32 = 64;

    /// Largest accepted `denoise_passes`: XeGTAO's further passes (a softer blur) are not
    /// implemented.
    pub const MAX_DENOISE_PASSES: u32 = 1;

    /// Checks `slices` is in 1..=[`Self::MAX_SLICES`], `steps` in 1..=[`Self::MAX_STEPS`] and
    /// `denoise_passes` at most [`Self::MAX_DENOISE_PASSES`]; returns
    /// [`crate::error::Error::InvalidArgument`] otherwise.
    pub fn validate(&self) -> Result<()> {
        check_range("gtao slices", self.slices, Self::MAX_SLICES)?;
        check_range("gtao steps", self.steps, Self::MAX_STEPS)?;
        if self.denoise_passes > Self::MAX_DENOISE_PASSES {
            return Err(Error::InvalidArgument(format!(
                "gtao denoise passes must be 0 or {}, got {}",
                Self::MAX_DENOISE_PASSES,
                self.denoise_passes
            )));
        }
        Ok(())
    }
}
