//! `ViewRangePass`: what a frame sees, so that the module can place each cascade level's
//! window over it (see `glsl/view_range.comp`). One pixel in [`STRIDE`] x [`STRIDE`] of the
//! host's depth is unprojected to the cascade's lattice and counted at every level: in its cell
//! of a [`CELLS`] x [`CELLS`] grid around the eye ([`CELLS_PER_WINDOW`] cells to a window's
//! side), and, within the level's columns, in its bin along w (8 voxels a bin, or more for a
//! level taller than [`MAX_BINS`] bins). The cells are counted twice: for every point, and for
//! the points within the level's slices along w, the ones it can shade; placement across w
//! reads the second where it holds any pixel (a level over roofs then follows the roofs, one
//! over the ground the ground, not the roofs nearer the eye above it). A compute pass into a
//! host-visible buffer per frame slot, read once the slot's frame completed: placement follows
//! the view a frame or more late.

use crate::desc::{AoInputs, MAX_LEVELS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{
    specialization_constants, Descriptor, Pipeline, PushDescriptorLayout, Specialization,
};
use crate::vk::resources::Buffer;
use crate::vk::Context;
use ash::vk;
use glam::DVec3;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Pixels between the pass's samples along x and y.
pub const STRIDE: u32 = 2;
/// Bins a level has at most along w.
pub const MAX_BINS: u32 = 512;
/// Cells along u and along v of a level's grid across w, centred on the eye.
pub const CELLS: u32 = 48;
/// Cells along each side of a level's window.
pub const CELLS_PER_WINDOW: u32 = 16;
/// Invocations of a workgroup along x and y (`glsl/view_range.comp`).
const GROUP: u32 = 8;
/// Counts a level has: its bins along w, then its cells, then its cells within its slices.
const LEVEL_COUNTS: usize = (MAX_BINS + 2 * CELLS * CELLS) as usize;

specialization_constants! {
    /// `glsl/view_range.comp`'s specialization constants.
    struct ViewRangeConstants {
        stride: i32 = 0,
        cells: i32 = 1,
        bins: i32 = 2,
    }
}

/// The buffer's header, as `glsl/view_range.comp` declares it (std430).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Header {
    voxel_from_ndc: [f32; 16],
    /// Levels, unused, columns along u and along v.
    shape: [i32; 4],
    /// The depth of "no geometry".
    depth_model: [f32; 4],
    /// The coarser levels' lattice from level 0's, in level 0's voxels (u, v, w).
    coarse_offset: [f32; 4],
    /// Per level: the window's first column (u, v), the w index of bin 0, log2 of a bin's
    /// voxels, the first column of cell (0, 0), a cell's columns, the window's slices [first,
    /// end) along w.
    levels: [[i32; 10]; MAX_LEVELS as usize],
}

/// Where one level's bins lie along its w, in its lattice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LevelBins {
    /// The w index of bin 0.
    pub base: i64,
    /// log2 of a bin's voxels along w.
    pub log2: u32,
}

/// Where one level's cells lie across w, in its lattice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LevelCells {
    /// The first column (u, v) of cell (0, 0).
    pub origin: [i64; 2],
    /// A cell's columns along u and v.
    pub size: [i64; 2],
}

/// One level as the pass reads it this frame.
#[derive(Debug, Clone, Copy)]
pub struct LevelColumns {
    /// The window's first column (u, v), in the level's lattice.
    pub start: [i64; 2],
    /// Its bins along w.
    pub bins: LevelBins,
    /// Its cells across w.
    pub cells: LevelCells,
    /// The w indices [first, end) of its slices (`[i64::MIN, i64::MAX]` before it has any).
    pub slices: [i64; 2],
}

/// What a frame saw at one level: pixels (one in [`STRIDE`] x [`STRIDE`]) per bin along w,
/// within the level's columns, and per cell across w, within the level's slices along w where
/// any pixel lay there, else of every point.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelSeen {
    /// Per bin along w.
    pub bins: Vec<u32>,
    /// Per cell, row by row ([`CELLS`] x [`CELLS`]).
    pub cells: Vec<u32>,
    /// Where the cells were.
    pub at: LevelCells,
}

/// What a frame saw, per level.
pub type Seen = Vec<LevelSeen>;

/// The pass: a pipeline and one host-visible buffer per frame slot.
pub struct ViewRangePass {
    ctx: Arc<Context>,
    pipeline: Pipeline,
    _descriptors: PushDescriptorLayout,
    buffers: Vec<Buffer>,
    levels: u32,
    /// Per slot: the cells its last recorded frame counted into, per level.
    cells: Vec<Vec<LevelCells>>,
}

impl ViewRangePass {
    /// The pass for `levels` levels over `slots` frame slots, its pipeline created through
    /// `cache` (null for none).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for more than [`MAX_LEVELS`] levels; [`Error::Vulkan`] when
    /// creation fails.
    pub fn new(
        ctx: &Arc<Context>,
        levels: u32,
        slots: usize,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        if levels == 0 || levels > MAX_LEVELS {
            return Err(Error::InvalidArgument(format!(
                "the view range takes 1 to {MAX_LEVELS} levels, got {levels}"
            )));
        }
        let descriptors = PushDescriptorLayout::new(
            ctx,
            "view range",
            vk::ShaderStageFlags::COMPUTE,
            &[
                vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
                vk::DescriptorType::STORAGE_BUFFER,
            ],
        )?;
        let pipeline = Pipeline::compute_cached(
            ctx,
            "view range",
            shaders::VIEW_RANGE_COMP,
            &[descriptors.layout()],
            0,
            &Specialization::of(&ViewRangeConstants {
                stride: STRIDE as i32,
                cells: CELLS as i32,
                bins: MAX_BINS as i32,
            }),
            cache,
        )?;
        let bytes = (std::mem::size_of::<Header>() + levels as usize * LEVEL_COUNTS * 4) as u64;
        let buffers = (0..slots)
            .map(|slot| {
                let mut b = Buffer::new(
                    ctx,
                    &format!("slicemap-ao view range slot {slot}"),
                    bytes,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    MemoryLocation::GpuToCpu,
                )?;
                b.mapped_mut()?.fill(0);
                Ok(b)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            ctx: ctx.clone(),
            pipeline,
            _descriptors: descriptors,
            buffers,
            levels,
            cells: vec![Vec::new(); slots],
        })
    }

    /// The slot's buffer (for the caller's barriers).
    pub fn buffer(&self, slot: usize) -> vk::Buffer {
        self.buffers[slot].handle()
    }

    /// What the slot's last recorded frame saw, once that frame completed.
    ///
    /// # Errors
    /// [`Error::Vulkan`] when the buffer cannot be mapped.
    pub fn read(&self, slot: usize) -> Result<Seen> {
        let bytes = &self.buffers[slot].mapped()?[std::mem::size_of::<Header>()..];
        let count = |i: usize| {
            let b = &bytes[i * 4..i * 4 + 4];
            u32::from_ne_bytes([b[0], b[1], b[2], b[3]])
        };
        Ok(self.cells[slot]
            .iter()
            .enumerate()
            .map(|(l, at)| {
                let base = l * LEVEL_COUNTS;
                let bins = MAX_BINS as usize;
                let cells = (CELLS * CELLS) as usize;
                let every = base + bins..base + bins + cells;
                let within = base + bins + cells..base + LEVEL_COUNTS;
                let read = if within.clone().any(|i| count(i) > 0) {
                    within
                } else {
                    every
                };
                LevelSeen {
                    bins: (base..base + bins).map(count).collect(),
                    cells: read.map(count).collect(),
                    at: *at,
                }
            })
            .collect())
    }

    /// Writes the slot's header and empties its bins, then records the pass over the host's
    /// depth image (in `inputs.depth_layout`, its writes visible to compute-shader reads: the
    /// caller's barrier) into the slot's buffer (its host reads ordered before: the slot's
    /// frame completed). `grid0` is the cascade's level 0 at its lattice's origin,
    /// `coarse_offset` where the coarser levels' lattice lies from it (in its voxels); `dims`
    /// the levels' columns along u and v.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a slot or level count out of range or a view-projection
    /// that is not invertible; [`Error::Vulkan`] when the buffer cannot be mapped.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid0: &SliceGrid,
        coarse_offset: DVec3,
        inputs: &AoInputs,
        dims: [u32; 2],
        levels: &[LevelColumns],
        extent: vk::Extent2D,
    ) -> Result<()> {
        if slot >= self.buffers.len() || levels.len() != self.levels as usize {
            return Err(Error::InvalidArgument(format!(
                "view range of slot {slot} with {} levels",
                levels.len()
            )));
        }
        let mut header = Header {
            voxel_from_ndc: (grid0.voxel_from_world() * inputs.world_from_ndc()?)
                .as_mat4()
                .to_cols_array(),
            shape: [
                self.levels as i32,
                MAX_BINS as i32,
                dims[0] as i32,
                dims[1] as i32,
            ],
            depth_model: [inputs.far_depth(), 0.0, 0.0, 0.0],
            coarse_offset: coarse_offset.as_vec3().extend(0.0).to_array(),
            levels: [[0; 10]; MAX_LEVELS as usize],
        };
        for (out, l) in header.levels.iter_mut().zip(levels) {
            let narrow = |x: i64| x.clamp(i32::MIN as i64, i32::MAX as i64) as i32;
            *out = [
                narrow(l.start[0]),
                narrow(l.start[1]),
                narrow(l.bins.base),
                l.bins.log2 as i32,
                narrow(l.cells.origin[0]),
                narrow(l.cells.origin[1]),
                narrow(l.cells.size[0].max(1)),
                narrow(l.cells.size[1].max(1)),
                narrow(l.slices[0]),
                narrow(l.slices[1]),
            ];
        }
        self.cells[slot] = levels.iter().map(|l| l.cells).collect();
        let buffer = &mut self.buffers[slot];
        let mapped = buffer.mapped_mut()?;
        let head = std::mem::size_of::<Header>();
        mapped[..head].copy_from_slice(bytemuck::bytes_of(&header));
        mapped[head..].fill(0);
        let descriptors = [
            Descriptor::SampledImage(inputs.depth, inputs.depth_layout),
            Descriptor::StorageBuffer(buffer.handle()),
        ];
        let pipeline = &self.pipeline;
        pipeline.bind(cmd, &[]);
        pipeline.push_descriptors(cmd, &descriptors);
        let groups = |n: u32| n.div_ceil(STRIDE).div_ceil(GROUP);
        unsafe {
            self.ctx
                .device
                .cmd_dispatch(cmd, groups(extent.width), groups(extent.height), 1)
        };
        Ok(())
    }
}
