//! `RepackPass`: 128-bit slab texels into an R8_UINT 2D array, so that an AO lookup fetches
//! one byte (8 consecutive slices) instead of 16.
//!
//! Output: `bytes`, `grid.byte_layers()` layers of the (u, v) raster; layer b holds slices
//! 8b .. 8b + 7, slice 8b + i in bit i. Left in layout GENERAL (written by compute, sampled by
//! the AO pass) so that the barrier between them is a pure memory dependency.

use crate::error::Result;
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{DescriptorSet, Pipeline};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

pub const BYTE_FORMAT: vk::Format = vk::Format::R8_UINT;

pub struct RepackPass {
    ctx: Arc<Context>,
    grid: SliceGrid,
    pub bytes: Image,
    pipeline: Pipeline,
    set: DescriptorSet,
}

impl RepackPass {
    pub fn new(ctx: &Arc<Context>, grid: &SliceGrid, slabs: &Image) -> Result<Self> {
        let (w, h) = grid.raster();
        let bytes = Image::new(
            ctx,
            &ImageDesc {
                name: "slicemap bytes",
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
        )?;
        let set = DescriptorSet::new(
            ctx,
            "repack",
            vk::ShaderStageFlags::COMPUTE,
            &[vk::DescriptorType::STORAGE_IMAGE; 2],
        )?;
        set.write_image(
            0,
            vk::DescriptorType::STORAGE_IMAGE,
            slabs.view,
            vk::ImageLayout::GENERAL,
        );
        set.write_image(
            1,
            vk::DescriptorType::STORAGE_IMAGE,
            bytes.view,
            vk::ImageLayout::GENERAL,
        );
        let pipeline = Pipeline::compute(ctx, "repack", shaders::REPACK_COMP, &[set.layout], 4)?;
        Ok(Self {
            ctx: ctx.clone(),
            grid: *grid,
            bytes,
            pipeline,
            set,
        })
    }

    /// Expects the slabs readable by compute in GENERAL and `bytes` writable by compute in
    /// GENERAL (the caller's barriers); leaves `bytes` with pending compute writes.
    pub fn record(&self, cmd: vk::CommandBuffer) {
        let (w, h) = self.grid.raster();
        self.pipeline.bind(cmd, &[self.set.set]);
        self.pipeline.push(cmd, &(self.grid.byte_layers() as i32));
        unsafe {
            self.ctx
                .device
                .cmd_dispatch(cmd, w.div_ceil(8), h.div_ceil(8), self.grid.attachments())
        };
    }
}
