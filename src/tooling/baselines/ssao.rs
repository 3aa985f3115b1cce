//! SSAO, the classic screen-space baseline: a normal-oriented hemisphere kernel of N samples
//! with a range check, over the G-buffer's depth (see `glsl/ssao.frag`). Recorded through
//! [`crate::tooling::baselines::ScreenSpacePass`].

use crate::error::Result;
use crate::tooling::baselines::check_range;

/// SSAO's quality parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SsaoParams {
    /// Kernel samples per pixel.
    pub samples: u32,
}

impl Default for SsaoParams {
    fn default() -> Self {
        Self { samples: 16 }
    }
}

impl SsaoParams {
    /// Largest accepted `samples`: the shader unrolls its loop over the kernel.
    pub const MAX_SAMPLES: u32 = 256;

    /// Checks `samples` is in 1..=[`Self::MAX_SAMPLES`]; returns
    /// [`crate::error::Error::InvalidArgument`] otherwise.
    pub fn validate(&self) -> Result<()> {
        check_range("ssao samples", self.samples, Self::MAX_SAMPLES)
    }
}
