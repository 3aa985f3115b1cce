//! `RepackPass`: the voxelizer's 128-bit slab texels into the layout the AO pass reads, the
//! union (OR) of a frame's slabs and the cached slabs of static objects.
//!
//! Every layout is a storage buffer of 128-bit texels ([`BrickShape`]): texel
//! `(L * bricks_v + bj) * bricks_u + bi` holds a brick of `x` x `y` columns, slices
//! `L * stride` .. `L * stride + bits - 1` of each; column (bi * x + i, bj * y + j) at bit
//! `(i + j * x) * bits` (word bit / 32, bit bit % 32). Slices at or past the grid's count, and
//! columns past its raster, read 0.
//! - **Bricks** (the default, [`SlicemapLayout::Bricks4x2`]): with the stride at half the
//!   window, the windows overlap by half, so that every chord of the tangent sphere lies in one
//!   window of each column and a brick costs one load for all its columns (see
//!   `glsl/ao.frag`).
//! - **Bytes** ([`SlicemapLayout::Bytes`]): 16 x 1 columns of 8 slices: one byte per column and
//!   8 slices, the first layout (then an R8_UINT image), read column by column by
//!   `glsl/ao_bytes.frag`, kept as the reference path.
//!
//! A storage buffer rather than an image: lavapipe's texel fetches cost a bounds check and a
//! format conversion each, its buffer loads a plain gather; on a GPU both go through the same
//! caches.

use crate::desc::SlicemapLayout;
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{specialization_constants, DescriptorSet, Pipeline, Specialization};
use crate::vk::resources::{Buffer, Image};
use crate::vk::Context;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

specialization_constants! {
    /// `glsl/repack.comp`'s specialization constants: the layout's brick shape.
    struct RepackConstants {
        brick_x: i32 = 0,
        brick_y: i32 = 1,
        window_bits: i32 = 2,
        window_stride: i32 = 3,
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    slices: i32,
    sources: u32,
    bricks_u: i32,
    bricks_v: i32,
    layers: i32,
    /// std430 aligns the ivec2 that follows to 8 bytes.
    _pad: i32,
    first_brick: [i32; 2],
    brick_count: [i32; 2],
}

/// Which slab images hold anything this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RepackSources {
    /// The slot's slabs (dynamic objects) are read.
    pub frame: bool,
    /// The static slabs (cached static objects) are read.
    pub statics: bool,
}

/// The slicemap as read back from the GPU (a copy of the repacked buffer), decoded by
/// [`Self::get`].
pub struct SlicemapBits {
    /// The layout the bytes are in.
    pub layout: SlicemapLayout,
    /// The grid's raster: columns along u and v.
    pub columns: (u32, u32),
    /// The storage's size: texels along u, v and layers ([`SlicemapLayout::extent`]).
    pub extent: (u32, u32, u32),
    /// The texels.
    pub bytes: Vec<u8>,
}

impl SlicemapBits {
    /// Whether voxel (i, j, `slice`) in (u, v, w) coordinates is filled. Expects `i`, `j` within
    /// the raster and `slice` below the grid's slices; only an index past the end of `bytes`
    /// panics.
    pub fn get(&self, i: u32, j: u32, slice: u32) -> bool {
        let s = self.layout.shape();
        let (w, h, _) = self.extent;
        let layer = slice / s.stride;
        let texel = ((layer * h + j / s.y) * w + i / s.x) as usize;
        let bit = ((i % s.x) + (j % s.y) * s.x) * s.bits + slice - layer * s.stride;
        let at = texel * 16 + (bit / 32) as usize * 4;
        let word = u32::from_le_bytes([
            self.bytes[at],
            self.bytes[at + 1],
            self.bytes[at + 2],
            self.bytes[at + 3],
        ]);
        (word >> (bit % 32)) & 1 != 0
    }
}

/// The repack pass: a compute dispatch per frame with one descriptor set per frame slot (see the
/// [module docs](self) for the output layouts).
pub struct RepackPass {
    ctx: Arc<Context>,
    grid: SliceGrid,
    layout: SlicemapLayout,
    pipeline: Pipeline,
    /// One set per (frame slabs, output) pair, each also reading the static slabs.
    sets: Vec<DescriptorSet>,
}

impl RepackPass {
    /// `pairs`: the (frame slabs, repacked output) of each frame slot, in slot order; outputs
    /// from [`Self::create_output`] with the same layout. The pipeline is created through
    /// `cache` (null: none).
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creating an object fails.
    pub fn new(
        ctx: &Arc<Context>,
        grid: &SliceGrid,
        layout: SlicemapLayout,
        static_slabs: &Image,
        pairs: &[(&Image, &Buffer)],
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let mut sets = Vec::new();
        let image = vk::DescriptorType::STORAGE_IMAGE;
        for (slot, (slabs, output)) in pairs.iter().enumerate() {
            let mut set = DescriptorSet::new(
                ctx,
                &format!("repack slot {slot}"),
                vk::ShaderStageFlags::COMPUTE,
                &[image, vk::DescriptorType::STORAGE_BUFFER, image],
            )?;
            set.write_image(0, image, slabs.view(), vk::ImageLayout::GENERAL);
            set.write_storage_buffer(1, output.handle());
            set.write_image(2, image, static_slabs.view(), vk::ImageLayout::GENERAL);
            sets.push(set);
        }
        let set_layout = sets.first().map(|s| s.layout()).unwrap_or_default();
        let b = layout.shape();
        let pipeline = Pipeline::compute_cached(
            ctx,
            "repack",
            shaders::REPACK_COMP,
            &[set_layout],
            std::mem::size_of::<Push>() as u32,
            &Specialization::of(&RepackConstants {
                brick_x: b.x as i32,
                brick_y: b.y as i32,
                window_bits: b.bits as i32,
                window_stride: b.stride as i32,
            }),
            cache,
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            grid: *grid,
            layout,
            pipeline,
            sets,
        })
    }

    /// A repacked slicemap of `layout` for this grid ([`SlicemapLayout::bytes`]): a
    /// device-local buffer that the repack writes as a storage buffer and the AO pass reads
    /// through its RGBA32UI texel view ([`Buffer::texel_view`]), also a transfer source for
    /// readbacks; its contents are undefined until the first repack.
    ///
    /// # Errors
    /// [`Error::Grid`] when its texels exceed the device's maxTexelBufferElements;
    /// [`Error::Vulkan`] or [`Error::Memory`] when creating it fails.
    pub fn create_output(
        ctx: &Arc<Context>,
        grid: &SliceGrid,
        layout: SlicemapLayout,
        name: &str,
    ) -> Result<Buffer> {
        let texels = layout.bytes(grid) / 16;
        let limit = u64::from(ctx.limits().max_texel_buffer_elements);
        if texels > limit {
            return Err(Error::Grid(format!(
                "the repacked slicemap needs {texels} texels, more than this device's \
                 maxTexelBufferElements ({limit}): lower the grid budget, or raise R or lower K"
            )));
        }
        let mut buffer = Buffer::new(
            ctx,
            name,
            layout.bytes(grid),
            vk::BufferUsageFlags::STORAGE_BUFFER
                | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER
                | vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::GpuOnly,
        )?;
        buffer.create_texel_view(vk::Format::R32G32B32A32_UINT, 16)?;
        Ok(buffer)
    }

    /// Expects the slot's slabs and the static slabs readable by compute in GENERAL, and the
    /// slot's output writable by compute (the caller's barriers); leaves the output with
    /// pending compute writes.
    pub fn record(&self, cmd: vk::CommandBuffer, slot: usize, sources: RepackSources) {
        let (w, h) = self.grid.raster();
        self.record_columns(cmd, slot, sources, [0, 0], [w, h]);
    }

    /// Like [`Self::record`] for the columns `offset` .. `offset + extent` only (whole bricks:
    /// multiples of the layout's brick; a cascade level's band), the rest of the output kept.
    pub fn record_columns(
        &self,
        cmd: vk::CommandBuffer,
        slot: usize,
        sources: RepackSources,
        offset: [u32; 2],
        extent: [u32; 2],
    ) {
        self.pipeline.bind(cmd, &[self.sets[slot].set()]);
        let (bw, bh, layers) = self.layout.extent(&self.grid);
        let s = self.layout.shape();
        let first = [offset[0] / s.x, offset[1] / s.y];
        let count = [
            (offset[0] + extent[0]).div_ceil(s.x) - first[0],
            (offset[1] + extent[1]).div_ceil(s.y) - first[1],
        ];
        let push = Push {
            slices: self.grid.slices() as i32,
            sources: sources.frame as u32 | (sources.statics as u32) << 1,
            bricks_u: bw as i32,
            bricks_v: bh as i32,
            layers: layers as i32,
            _pad: 0,
            first_brick: [first[0] as i32, first[1] as i32],
            brick_count: [count[0] as i32, count[1] as i32],
        };
        self.pipeline.push(cmd, &push);
        // One invocation per brick and slab attachment.
        unsafe {
            self.ctx.device.cmd_dispatch(
                cmd,
                count[0].div_ceil(8),
                count[1].div_ceil(8),
                self.grid.attachments(),
            )
        };
    }
}

#[cfg(test)]
mod tests {
    use super::SlicemapLayout;

    /// `glsl/ao.frag` reads a brick's row of columns as whole 32-bit words of its texel.
    #[test]
    fn brick_rows_are_whole_words() {
        for layout in SlicemapLayout::ALL {
            if let Some(b) = layout.brick() {
                assert_eq!((b.x * b.bits) % 32, 0, "{layout:?}");
                assert_eq!(b.x * b.y * b.bits, 128, "{layout:?}: one RGBA32UI texel");
            }
        }
    }
}
