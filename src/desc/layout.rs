//! How the repacked slicemap stores the slices (the passes' layout is in `passes/repack.rs`).

use crate::error::{Error, Result};
use crate::grid::SliceGrid;

/// A brick: `x` x `y` columns, windows of `bits` consecutive slices starting every `stride`
/// slices, `x * y * bits` = 128 (one RGBA32UI texel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BrickShape {
    /// Columns along u (a power of two).
    pub x: u32,
    /// Columns along v (a power of two).
    pub y: u32,
    /// Slices per window.
    pub bits: u32,
    /// Slices from one window layer to the next (`bits` or `bits / 2`).
    pub stride: u32,
}

/// How the repacked slicemap stores the slices (see docs/design.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SlicemapLayout {
    /// Bricks of 4 x 2 columns x 16 slices, windows overlapping by 8: the fastest measured
    /// (docs/performance.md).
    #[default]
    Bricks4x2,
    /// Bricks of 2 x 2 columns x 32 slices, windows overlapping by 16.
    Bricks2x2,
    /// Bricks of 4 x 4 columns x 8 slices, windows side by side.
    Bricks4x4,
    /// One column per R8 texel, 8 slices: the reference path.
    Bytes,
}

impl SlicemapLayout {
    /// Every layout.
    pub const ALL: [SlicemapLayout; 4] = [
        SlicemapLayout::Bricks4x2,
        SlicemapLayout::Bricks2x2,
        SlicemapLayout::Bricks4x4,
        SlicemapLayout::Bytes,
    ];

    /// "bricks4x2", "bricks2x2", "bricks4x4" or "bytes".
    pub fn name(self) -> &'static str {
        match self {
            SlicemapLayout::Bricks4x2 => "bricks4x2",
            SlicemapLayout::Bricks2x2 => "bricks2x2",
            SlicemapLayout::Bricks4x4 => "bricks4x4",
            SlicemapLayout::Bytes => "bytes",
        }
    }

    /// The layout called `name` (see [`Self::name`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for another name.
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|l| l.name()).collect();
                Error::InvalidArgument(format!(
                    "unknown slicemap layout '{name}' (one of {})",
                    names.join(", ")
                ))
            })
    }

    /// The brick shape, `None` for [`SlicemapLayout::Bytes`]. A brick's row of columns
    /// (x * bits) is whole 32-bit words: the AO shader's column loop shifts rows word by word.
    pub fn brick(self) -> Option<BrickShape> {
        let shape = |x, y, bits, stride| Some(BrickShape { x, y, bits, stride });
        match self {
            SlicemapLayout::Bricks4x2 => shape(4, 2, 16, 8),
            SlicemapLayout::Bricks2x2 => shape(2, 2, 32, 16),
            SlicemapLayout::Bricks4x4 => shape(4, 4, 8, 8),
            SlicemapLayout::Bytes => None,
        }
    }

    /// The storage's shape: the brick, or for the bytes layout 16 x 1 columns of 8 slices.
    pub fn shape(self) -> BrickShape {
        self.brick().unwrap_or(BrickShape {
            x: 16,
            y: 1,
            bits: 8,
            stride: 8,
        })
    }

    /// Size (texels along u, v; layers) of the repacked slicemap for `grid`.
    pub fn extent(self, grid: &SliceGrid) -> (u32, u32, u32) {
        let (w, h) = grid.raster();
        let s = self.shape();
        (
            w.div_ceil(s.x),
            h.div_ceil(s.y),
            grid.slices().div_ceil(s.stride),
        )
    }

    /// Bytes of one repacked slicemap for `grid` (16 a texel).
    pub fn bytes(self, grid: &SliceGrid) -> u64 {
        let (w, h, layers) = self.extent(grid);
        w as u64 * h as u64 * layers as u64 * 16
    }
}
