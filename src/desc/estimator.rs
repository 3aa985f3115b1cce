//! What the AO pass estimates.

use crate::error::{Error, Result};

/// What the AO pass estimates at each pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// The paper's quantity: the empty fraction of the tangent sphere of radius R above the
    /// shaded point, integrated densely over the slicemap's columns.
    Sphere,
    /// What ray-traced AO computes: the cosine-weighted fraction of the hemisphere around the
    /// normal whose segments of length 2R meet no filled voxel, over `directions` fixed
    /// directions (1 to [`Estimator::MAX_DIRECTIONS`]) in each pixel's tangent frame, each
    /// 4x4 block of pixels marching sixteen interleaved sets that the upsample pass averages
    /// (2x2 blocks and four sets at half resolution; see `glsl/ao_cosine.glsl`). Brick layouts
    /// only.
    Cosine {
        /// Directions per pixel.
        directions: u32,
    },
}

impl Default for Estimator {
    /// The cosine estimator with [`Estimator::DEFAULT_DIRECTIONS`].
    fn default() -> Self {
        Self::cosine()
    }
}

impl Estimator {
    /// The most directions [`Estimator::Cosine`] takes.
    pub const MAX_DIRECTIONS: u32 = 64;
    /// The cosine estimator's default direction count.
    pub const DEFAULT_DIRECTIONS: u32 = 8;

    /// The cosine estimator with its default direction count.
    pub const fn cosine() -> Self {
        Estimator::Cosine {
            directions: Self::DEFAULT_DIRECTIONS,
        }
    }

    /// "sphere" or "cosine".
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Sphere => "sphere",
            Estimator::Cosine { .. } => "cosine",
        }
    }

    /// The cosine estimator's direction count (`None` for the sphere).
    pub fn directions(self) -> Option<u32> {
        match self {
            Estimator::Sphere => None,
            Estimator::Cosine { directions } => Some(directions),
        }
    }

    /// Checks the direction count.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a cosine estimator with 0 or more than
    /// [`Estimator::MAX_DIRECTIONS`] directions.
    pub fn check(self) -> Result<()> {
        match self {
            Estimator::Cosine { directions }
                if !(1..=Self::MAX_DIRECTIONS).contains(&directions) =>
            {
                Err(Error::InvalidArgument(format!(
                    "the cosine estimator takes 1 to {} directions, got {directions}",
                    Self::MAX_DIRECTIONS
                )))
            }
            _ => Ok(()),
        }
    }

    /// Samples per direction of the cosine march for R of `radius` voxels: a voxel apart
    /// over 2R, at least one.
    pub fn cosine_steps(radius: f32) -> u32 {
        ((2.0 * radius as f64).ceil() as u32).max(1)
    }
}
