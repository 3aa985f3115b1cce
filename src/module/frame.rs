//! Recording a frame: voxelize, repack and AO into the host's command buffer, with the barriers
//! between them and a timestamp pair around each.

#[cfg(test)]
use super::SkipBarrier;
use super::{AoModule, Motion, Pass, PassTimings};
use crate::error::{Error, Result};
use crate::passes::ao::{AoInputs, LoadCount};
use crate::passes::repack::RepackSources;
use crate::vk::barrier::{self, Access};
use crate::vk::resources::{Buffer, Image};
use crate::vk::timestamps::TimestampPool;
use ash::vk;

/// One frame slot's own resources and the last access to each.
pub(super) struct FrameSlot {
    pub(super) slabs: Image,
    pub(super) slabs_access: Access,
    pub(super) slicemap: Buffer,
    pub(super) slicemap_access: Access,
    pub(super) ao: Image,
    pub(super) ao_access: Access,
    /// The AO pass's target at half resolution (the upsample's input).
    pub(super) half: Option<Image>,
    pub(super) half_access: Access,
    /// The bent normals, when the module writes them.
    pub(super) bent: Option<Image>,
    pub(super) bent_access: Access,
    pub(super) timestamps: TimestampPool,
}

impl AoModule {
    /// Records everything for one frame into `cmd`: [`Self::begin_frame`], voxelize, repack and
    /// AO (see [`Self::record_ao`] for the inputs' expected state).
    pub fn record_frame(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
    ) -> Result<()> {
        self.begin_frame(cmd, slot)?;
        self.record_voxelize(cmd, slot)?;
        self.record_repack(cmd, slot)?;
        self.record_ao(cmd, slot, inputs, None)
    }

    /// Resets the slot's timestamp queries, so that passes not recorded this frame read as
    /// unavailable. The host must have read the slot's previous timings before (they are
    /// available once its previous submission completed).
    pub fn begin_frame(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        self.slot(slot)?.timestamps.reset(cmd);
        Ok(())
    }

    /// Voxelizes the dynamic objects into the slot's slabs, and the static ones into the cached
    /// slabs when they changed. Touches only the module's own images.
    pub fn record_voxelize(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        self.slot(slot)?;
        let statics = self.static_dirty.then(|| self.draws(Motion::Static));
        let dynamics = self.draws(Motion::Dynamic);
        if let Some(s) = &statics {
            self.voxelize.prepare(s, &self.static_slabs)?;
        }
        self.voxelize.prepare(&dynamics, &self.slots[slot].slabs)?;

        let _label = self.ctx.label(cmd, "slicemap-ao voxelize");
        let s = &self.slots[slot];
        s.timestamps.begin(cmd, Pass::Voxelize as u32);
        if let Some(statics) = statics {
            let _label = self.ctx.label(cmd, "static objects");
            self.static_access =
                self.voxelize
                    .record(cmd, &statics, &self.static_slabs, self.static_access)?;
            self.static_count = statics.len();
            self.static_dirty = false;
        }
        let access = {
            let _label = self.ctx.label(cmd, "dynamic objects");
            self.voxelize
                .record(cmd, &dynamics, &s.slabs, s.slabs_access)?
        };
        s.timestamps.end(cmd, Pass::Voxelize as u32);
        self.slots[slot].slabs_access = access;
        Ok(())
    }

    /// Repacks the union of the slot's slabs and the static slabs into the slot's slicemap, which
    /// the next [`Self::record_ao`] (of any slot) reads.
    pub fn record_repack(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        let d = &self.ctx.device;
        let s = self.slot(slot)?;
        let _label = self.ctx.label(cmd, "slicemap-ao repack");
        barrier::record(
            d,
            cmd,
            &[
                // Voxel writes (raster or merge) complete before repack reads the slabs.
                barrier::image(
                    s.slabs.image,
                    s.slabs.range(),
                    s.slabs_access,
                    Access::ComputeStorageRead,
                    false,
                ),
                barrier::image(
                    self.static_slabs.image,
                    self.static_slabs.range(),
                    self.static_access,
                    Access::ComputeStorageRead,
                    false,
                ),
            ],
            // The slicemap is overwritten only after its last readers (an earlier AO pass).
            &[barrier::buffer(
                s.slicemap.buffer,
                s.slicemap_access,
                Access::ComputeStorageWrite,
            )],
        );
        s.timestamps.begin(cmd, Pass::Repack as u32);
        let sources = RepackSources {
            frame: true,
            statics: self.static_count > 0,
        };
        self.repack.record(cmd, slot, sources);
        s.timestamps.end(cmd, Pass::Repack as u32);
        let s = &mut self.slots[slot];
        s.slabs_access = Access::ComputeStorageRead;
        s.slicemap_access = Access::ComputeStorageWrite;
        self.static_access = Access::ComputeStorageRead;
        self.latest_slicemap = Some(slot);
        Ok(())
    }

    /// Records the AO of one frame from the host's depth and normal images and the latest
    /// repacked slicemap (at half resolution: the AO pass, then the upsample).
    ///
    /// On entry the host's depth and normal images must be in the layouts `inputs` names, with
    /// their writes made visible to FRAGMENT_SHADER reads (SHADER_SAMPLED_READ) by the host's
    /// barrier. `target`: `None` writes the slot's own AO image ([`Self::ao_image`]); a host
    /// image view (of the module's output format and size, COLOR_ATTACHMENT usage) must be in
    /// COLOR_ATTACHMENT_OPTIMAL with earlier accesses ordered before COLOR_ATTACHMENT_OUTPUT.
    /// On exit the target holds colour-attachment writes (COLOR_ATTACHMENT_OUTPUT,
    /// COLOR_ATTACHMENT_WRITE) in COLOR_ATTACHMENT_OPTIMAL, and the host's images are as they were.
    pub fn record_ao(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<vk::ImageView>,
    ) -> Result<()> {
        self.record_ao_variant(cmd, slot, inputs, target, false)
    }

    /// Like [`Self::record_ao`] with the instrumented AO shader, which counts its slicemap
    /// texel loads: once the frame has completed, [`Self::load_count`] holds them (one counter
    /// for the module: at most one counting frame in flight). For profiling, not every frame;
    /// needs [`ModuleDesc::count_loads`](super::ModuleDesc::count_loads).
    pub fn record_ao_counting_loads(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<vk::ImageView>,
    ) -> Result<()> {
        self.record_ao_variant(cmd, slot, inputs, target, true)
    }

    /// The loads the last counting frame made ([`Self::record_ao_counting_loads`]); read after
    /// it completed.
    pub fn load_count(&self) -> Result<LoadCount> {
        self.ao.load_count()
    }

    /// The last counting frame's record per AO-pass pixel: the sphere's centre in voxels and
    /// 1 + its loads (zeros where nothing was sampled), to check against
    /// [`analytic_loads`](crate::passes::ao::analytic_loads).
    pub fn load_records(&self) -> Result<Vec<[f32; 4]>> {
        self.ao.load_records()
    }

    fn record_ao_variant(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<vk::ImageView>,
        count: bool,
    ) -> Result<()> {
        self.slot(slot)?;
        let source = self.latest_slicemap.ok_or_else(|| {
            Error::InvalidArgument("record_ao before any record_repack: no slicemap yet".into())
        })?;
        let d = &self.ctx.device;
        let _label = self.ctx.label(cmd, "slicemap-ao ao");
        let mut images = Vec::new();
        let mut buffers = Vec::new();
        let src = &self.slots[source];
        #[cfg(test)]
        let skipped = self.skip_barrier == Some(SkipBarrier::RepackToAo);
        #[cfg(not(test))]
        let skipped = false;
        if src.slicemap_access != Access::FragmentStorageRead && !skipped {
            // Repack's writes complete before AO loads them.
            buffers.push(barrier::buffer(
                src.slicemap.buffer,
                src.slicemap_access,
                Access::FragmentStorageRead,
            ));
        }
        let s = &self.slots[slot];
        if target.is_none() {
            // The slot's AO image is overwritten after its last reader (e.g. a readback).
            images.push(barrier::image(
                s.ao.image,
                s.ao.range(),
                s.ao_access,
                Access::ColorAttachmentWrite,
                true,
            ));
        }
        let bent_target = match &s.bent {
            Some(bent) if !count => {
                // The bent normals are overwritten after their last reader (e.g. a readback).
                images.push(barrier::image(
                    bent.image,
                    bent.range(),
                    s.bent_access,
                    Access::ColorAttachmentWrite,
                    true,
                ));
                Some(bent.view)
            }
            _ => None,
        };
        if let Some(half) = &s.half {
            // The half-resolution AO is overwritten after the last upsample read it.
            images.push(barrier::image(
                half.image,
                half.range(),
                s.half_access,
                Access::ColorAttachmentWrite,
                true,
            ));
        }
        barrier::record(d, cmd, &images, &buffers);
        let output = target.unwrap_or(s.ao.view);
        let ao_target = s.half.as_ref().map_or(output, |h| h.view);
        let slicemap = src.slicemap.buffer;
        s.timestamps.begin(cmd, Pass::Ao as u32);
        if count {
            self.ao
                .record_counting_loads(cmd, slot, &self.grid, inputs, slicemap, ao_target)?;
        } else {
            self.ao.record(
                cmd,
                slot,
                &self.grid,
                inputs,
                slicemap,
                ao_target,
                bent_target,
            )?;
        }
        s.timestamps.end(cmd, Pass::Ao as u32);
        if let (Some(half), Some(upsample)) = (&s.half, &mut self.upsample) {
            let _label = self.ctx.label(cmd, "slicemap-ao upsample");
            barrier::record(
                d,
                cmd,
                // The half-resolution AO is written before the upsample samples it.
                &[barrier::image(
                    half.image,
                    half.range(),
                    Access::ColorAttachmentWrite,
                    Access::FragmentSampledRead,
                    false,
                )],
                &[],
            );
            s.timestamps.begin(cmd, Pass::Upsample as u32);
            upsample.record(cmd, slot, &self.grid, inputs, half.view, output)?;
            s.timestamps.end(cmd, Pass::Upsample as u32);
            self.slots[slot].half_access = Access::FragmentSampledRead;
        }
        self.slots[source].slicemap_access = Access::FragmentStorageRead;
        if target.is_none() {
            self.slots[slot].ao_access = Access::ColorAttachmentWrite;
        }
        if bent_target.is_some() {
            self.slots[slot].bent_access = Access::ColorAttachmentWrite;
        }
        Ok(())
    }

    /// The slot's bent-normal image ([`ModuleDesc::bent_normal_format`](super::ModuleDesc::bent_normal_format)),
    /// `None` when the module writes none. After [`Self::record_ao`] it holds colour-attachment
    /// writes (COLOR_ATTACHMENT_OUTPUT, COLOR_ATTACHMENT_WRITE) in COLOR_ATTACHMENT_OPTIMAL;
    /// frames recorded with [`Self::record_ao_counting_loads`] leave it as it was.
    pub fn bent_normal_image(&self, slot: usize) -> Result<Option<&Image>> {
        Ok(self.slot(slot)?.bent.as_ref())
    }

    /// Records a copy of the slot's bent-normal image into `buffer` (texels of the module's
    /// bent-normal format, rows top first).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the module writes no bent normals.
    pub fn record_bent_normal_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        buffer: &Buffer,
    ) -> Result<()> {
        let s = self.slot(slot)?;
        let bent = s.bent.as_ref().ok_or_else(|| {
            Error::InvalidArgument("the module was built without bent normals".into())
        })?;
        let access = bent.record_copy_to_buffer(cmd, s.bent_access, buffer);
        self.slots[slot].bent_access = access;
        Ok(())
    }

    /// The slot's AO image (the module's output format); see [`Self::record_ao`] for its state.
    pub fn ao_image(&self, slot: usize) -> Result<&Image> {
        Ok(&self.slot(slot)?.ao)
    }

    /// Timings of the slot's last frame, without waiting: read them once the host knows that
    /// frame completed (a frame later), before recording into the slot again.
    pub fn timings(&self, slot: usize) -> Result<PassTimings> {
        let pool = &self.slot(slot)?.timestamps;
        let ticks = pool.ticks()?;
        let mut t = PassTimings::default();
        for (i, tick) in ticks.iter().enumerate().take(Pass::COUNT) {
            t.ticks[i] = *tick;
            t.millis[i] = tick.map(|tk| pool.millis(tk));
        }
        Ok(t)
    }

    /// Records a copy of the slot's AO image into `buffer` (R8 or R16 texels, rows top first).
    pub fn record_ao_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        buffer: &Buffer,
    ) -> Result<()> {
        let s = self.slot(slot)?;
        let access = s.ao.record_copy_to_buffer(cmd, s.ao_access, buffer);
        self.slots[slot].ao_access = access;
        Ok(())
    }

    /// Records a copy of the latest repacked slicemap into `buffer` (layer after layer, rows of
    /// texels; [`SlicemapBits`](crate::passes::repack::SlicemapBits) decodes it), for checks and
    /// debugging.
    pub fn record_slicemap_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        buffer: &Buffer,
    ) -> Result<()> {
        let slot = self
            .latest_slicemap
            .ok_or_else(|| Error::InvalidArgument("no slicemap yet: record_repack first".into()))?;
        let s = &self.slots[slot];
        let access = s.slicemap.record_copy_to(cmd, s.slicemap_access, buffer)?;
        self.slots[slot].slicemap_access = access;
        Ok(())
    }
}
