//! The passes of a frame and their GPU times, one enum and one timing record for the module
//! and for the hosts around it.

/// The passes of a frame, in recording order; the index of each one's timestamp pair.
///
/// The module records [`Pass::Voxelize`], [`Pass::Repack`] and [`Pass::Ao`]; [`Pass::GBuffer`]
/// is the host's own pass, timed by hosts that have one (the standalone host does).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    /// Voxelization of static and dynamic objects into slabs.
    Voxelize = 0,
    /// Slabs to the slicemap the AO pass reads.
    Repack = 1,
    /// The host's depth and normals (not recorded by the module).
    GBuffer = 2,
    /// The AO image from the host's depth and normals (at half resolution, the half image).
    Ao = 3,
    /// Half-resolution AO to the full-size output (only with `ao_scale` 0.5).
    Upsample = 4,
    /// A host's filter after the AO (the standalone host's GTAO denoiser; not recorded by the
    /// module).
    Denoise = 5,
    /// What the frame sees along the cascade levels' depth axis, read back to place them
    /// (cascades only).
    ViewRange = 6,
}

impl Pass {
    /// How many passes there are.
    pub const COUNT: usize = 7;

    /// Every pass, in recording order (the index of each is `pass as usize`).
    pub const ALL: [Pass; Pass::COUNT] = [
        Pass::Voxelize,
        Pass::Repack,
        Pass::GBuffer,
        Pass::Ao,
        Pass::Upsample,
        Pass::Denoise,
        Pass::ViewRange,
    ];

    /// Lower-case name for reports and JSON keys: "voxelize", "repack", "gbuffer", "ao",
    /// "upsample", "denoise", "view_range".
    pub fn name(self) -> &'static str {
        match self {
            Pass::Voxelize => "voxelize",
            Pass::Repack => "repack",
            Pass::GBuffer => "gbuffer",
            Pass::Ao => "ao",
            Pass::Upsample => "upsample",
            Pass::Denoise => "denoise",
            Pass::ViewRange => "view_range",
        }
    }
}

/// GPU times of one frame's passes, from timestamp queries; `None` for a pass that was not
/// recorded in that frame (or has not completed).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PassTimings {
    /// GPU milliseconds per pass, indexed by [`Pass`] (`pass as usize`).
    pub millis: [Option<f64>; Pass::COUNT],
    /// Raw (begin, end) timestamp ticks per pass (masked to the queue's valid bits), for ordering
    /// checks.
    pub ticks: [Option<(u64, u64)>; Pass::COUNT],
}

impl PassTimings {
    /// Milliseconds of `pass`; `None` if it was not recorded or has not completed.
    pub fn get(&self, pass: Pass) -> Option<f64> {
        self.millis[pass as usize]
    }

    /// Milliseconds of `pass`, 0 when it was not recorded (for sums and tables).
    pub fn ms(&self, pass: Pass) -> f64 {
        self.get(pass).unwrap_or(0.0)
    }

    /// Sum of the recorded passes' milliseconds (GPU time between passes not included).
    pub fn total(&self) -> f64 {
        self.millis.iter().flatten().sum()
    }

    /// Per-pass median over frames, over the frames that recorded the pass (`None` where none
    /// did); ticks are the last frame's.
    pub fn median<'a>(frames: impl IntoIterator<Item = &'a PassTimings>) -> PassTimings {
        let frames: Vec<&PassTimings> = frames.into_iter().collect();
        let mut out = frames.last().map(|f| **f).unwrap_or_default();
        for (i, m) in out.millis.iter_mut().enumerate() {
            let v: Vec<f64> = frames.iter().filter_map(|f| f.millis[i]).collect();
            *m = median(&v);
        }
        out
    }
}

/// The median of `values` (the mean of the middle two for an even count); `None` for none.
pub(crate) fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => None,
        n if n % 2 == 1 => Some(v[n / 2]),
        n => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_takes_the_frames_that_recorded_each_pass() {
        let frame = |ao: Option<f64>| PassTimings {
            millis: [Some(1.0), None, None, ao, None, None, None],
            ..Default::default()
        };
        let m = PassTimings::median(&[frame(Some(3.0)), frame(None), frame(Some(5.0))]);
        assert_eq!(m.get(Pass::Voxelize), Some(1.0));
        assert_eq!(m.get(Pass::Repack), None);
        assert_eq!(m.get(Pass::Ao), Some(4.0));
        assert_eq!(m.ms(Pass::GBuffer), 0.0);
        assert_eq!(m.total(), 5.0);
    }
}
