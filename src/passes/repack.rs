//! `RepackPass`: 128-bit slab texels into an R8_UINT 2D array, so that an AO lookup fetches
//! one byte (8 consecutive slices) instead of 16. The bytes are the union (OR) of a frame's
//! slabs and the cached slabs of static objects.
//!
//! Output: a bytes image from [`RepackPass::create_bytes`], `grid.byte_layers()` layers of the
//! (u, v) raster; layer b holds slices 8b .. 8b + 7, slice 8b + i in bit i. Written and read in
//! layout GENERAL (written by compute, sampled by the AO pass) so that the barrier between them
//! is a pure memory dependency.

use crate::error::Result;
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{DescriptorSet, Pipeline};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

/// Format of the repacked slicemap: 8 slices per texel.
pub const BYTE_FORMAT: vk::Format = vk::Format::R8_UINT;

#[repr(C)]
#[derive(Clone, Copy)]
struct Push {
    byte_layers: i32,
    sources: u32,
}

/// Which slab images hold anything this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RepackSources {
    /// The slot's slabs (dynamic objects) are read.
    pub frame: bool,
    /// The static slabs (cached static objects) are read.
    pub statics: bool,
}

/// The repack pass: a compute dispatch per frame with one descriptor set per frame slot (see the
/// [module docs](self) for the output layout).
pub struct RepackPass {
    ctx: Arc<Context>,
    grid: SliceGrid,
    pipeline: Pipeline,
    /// One set per (frame slabs, bytes) pair, each also reading the static slabs.
    sets: Vec<DescriptorSet>,
}

impl RepackPass {
    /// `pairs`: the (frame slabs, bytes) of each frame slot, in slot order.
    pub fn new(
        ctx: &Arc<Context>,
        grid: &SliceGrid,
        static_slabs: &Image,
        pairs: &[(&Image, &Image)],
    ) -> Result<Self> {
        let mut sets = Vec::new();
        let storage = vk::DescriptorType::STORAGE_IMAGE;
        for (slot, (slabs, bytes)) in pairs.iter().enumerate() {
            let set = DescriptorSet::new(
                ctx,
                &format!("repack slot {slot}"),
                vk::ShaderStageFlags::COMPUTE,
                &[storage; 3],
            )?;
            set.write_image(0, storage, slabs.view, vk::ImageLayout::GENERAL);
            set.write_image(1, storage, bytes.view, vk::ImageLayout::GENERAL);
            set.write_image(2, storage, static_slabs.view, vk::ImageLayout::GENERAL);
            sets.push(set);
        }
        let layout = sets.first().map(|s| s.layout).unwrap_or_default();
        let pipeline = Pipeline::compute(
            ctx,
            "repack",
            shaders::REPACK_COMP,
            &[layout],
            std::mem::size_of::<Push>() as u32,
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            grid: *grid,
            pipeline,
            sets,
        })
    }

    /// A bytes image for this grid: [`BYTE_FORMAT`], `grid.byte_layers()` layers of the (u, v)
    /// raster, with STORAGE, SAMPLED and TRANSFER_SRC usage; its contents are undefined until the
    /// first repack.
    pub fn create_bytes(ctx: &Arc<Context>, grid: &SliceGrid, name: &str) -> Result<Image> {
        let (w, h) = grid.raster();
        Image::new(
            ctx,
            &ImageDesc {
                name,
                format: BYTE_FORMAT,
                extent: vk::Extent2D {
                    width: w,
                    height: h,
                },
                layers: grid.byte_layers(),
                usage: vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_SRC,
                array: true,
                layer_views: false,
            },
        )
    }

    /// Expects the slot's slabs and the static slabs readable by compute in GENERAL, and the
    /// slot's bytes writable by compute in GENERAL (the caller's barriers); leaves the bytes
    /// with pending compute writes.
    pub fn record(&self, cmd: vk::CommandBuffer, slot: usize, sources: RepackSources) {
        let (w, h) = self.grid.raster();
        self.pipeline.bind(cmd, &[self.sets[slot].set]);
        let push = Push {
            byte_layers: self.grid.byte_layers() as i32,
            sources: sources.frame as u32 | (sources.statics as u32) << 1,
        };
        self.pipeline.push(cmd, &push);
        unsafe {
            self.ctx
                .device
                .cmd_dispatch(cmd, w.div_ceil(8), h.div_ceil(8), self.grid.attachments())
        };
    }
}
