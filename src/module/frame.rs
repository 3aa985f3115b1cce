//! Recording a frame: voxelize, repack and AO into the host's command buffer, with the barriers
//! between them and a timestamp pair around each; the frame's lifecycle (begun, submitted).

use super::objects::DrawPlace;
#[cfg(test)]
use super::SkipBarrier;
use super::{AoModule, Gpu, OpenFrame, Pass, PassTimings, Tracked};
use crate::bounds::BoxIndex;
use crate::cascade::{Cascade, ColumnRect, Placement};
use crate::desc::{AoInputs, AoTarget};
use crate::error::{Error, Result};
use crate::passes::ao::{CascadeLevelView, LoadCount};
use crate::passes::repack::RepackSources;
use crate::passes::view_range::LevelColumns;
use crate::passes::voxelize::VoxelRegion;
use crate::vk::barrier::{self, Access};
use crate::vk::resources::{Buffer, Image};
use ash::vk;
use glam::DVec3;

/// One frame slot's own resources at one level (their last accesses are in `Tracked`; the AO
/// images are in `Screen`).
pub(super) struct LevelSlot {
    pub(super) slabs: Image,
    pub(super) slicemap: Buffer,
}

/// The voxelizer's regions for `rects` of `level`'s window at `placement`: each rectangle's
/// storage pieces with the draws whose world boxes reach them (all draws for a single grid's
/// whole window), in the draws' order. `index`, when given, holds the draws' boxes by
/// position: a piece then looks at the draws near it rather than at all of them.
fn regions<D: DrawPlace>(
    cascade: &Cascade,
    level: u32,
    placement: Placement,
    rects: &[ColumnRect],
    draws: &[D],
    index: Option<&BoxIndex>,
) -> Vec<VoxelRegion> {
    let voxel = cascade.voxel(level);
    let grid = cascade.window(level, placement);
    let [ua, va, _] = grid.axes();
    // A cell of the index costs about as much to look at as a few boxes to test.
    let max_cells = draws.len() / 4;
    let mut near = Vec::new();
    let mut out = Vec::new();
    for rect in rects {
        for piece in cascade.pieces(level, placement, *rect) {
            // The piece's world box (its columns, the window's slices), a voxel wider.
            let mut reach = cascade.window_box(level, placement);
            for (i, a) in [ua, va].into_iter().enumerate() {
                let from = |g: i64| grid.origin[a] + (g - placement.start[i]) as f64 * voxel;
                reach.min[a] = from(piece.columns.min[i]);
                reach.max[a] = from(piece.columns.max[i]);
            }
            reach.min -= DVec3::splat(voxel);
            reach.max += DVec3::splat(voxel);
            // (A single grid's whole window takes every draw, in order.)
            let whole = !cascade.scrolls() && *rect == cascade.columns(placement);
            let indexed = !whole && index.is_some_and(|i| i.near(&reach, max_cells, &mut near));
            let piece_draws = match indexed {
                true => near
                    .iter()
                    .filter_map(|&i| draws[i as usize].placed())
                    .filter(|d| d.world_bounds.meets(&reach))
                    .map(|d| d.in_region(&piece.voxel_from_world, voxel))
                    .collect(),
                false => draws
                    .iter()
                    .filter_map(DrawPlace::placed)
                    .filter(|d| whole || d.world_bounds.meets(&reach))
                    .map(|d| d.in_region(&piece.voxel_from_world, voxel))
                    .collect(),
            };
            out.push(VoxelRegion {
                offset: piece.offset,
                extent: piece.extent,
                draws: piece_draws,
            });
        }
    }
    // Pieces of one rectangle are disjoint; of two band rectangles too.
    out
}

impl AoModule {
    /// Records everything for one frame into `cmd` after [`Self::begin_frame`]: voxelize,
    /// repack and AO (see [`Self::record_ao`] for the inputs' expected state).
    ///
    /// # Errors
    /// As the three calls.
    ///
    /// # Safety
    /// As [`Self::record_voxelize`] and [`Self::record_ao`].
    pub unsafe fn record_frame(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
    ) -> Result<()> {
        // The camera the cascade levels follow: the view's origin and direction.
        self.set_camera_view(&inputs.view, &inputs.projection)?;
        unsafe {
            self.record_voxelize(cmd, slot)?;
            self.record_repack(cmd, slot)?;
            self.record_ao(cmd, slot, inputs, None)
        }
    }

    /// Opens a frame in `slot`, recorded into `cmd`: resets the slot's timestamp queries (so
    /// that passes not recorded this frame read as unavailable), destroys retired objects no
    /// frame can use any more, and starts from the state the last submitted frame left (a
    /// frame opened before and never marked submitted is discarded).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a slot out of range.
    ///
    /// # Safety
    /// `cmd` is a primary command buffer of the context's device, from a pool of its queue
    /// family, in the recording state and outside any render pass instance. The slot's previous
    /// submission, if any, has completed (the host waited for it), and the host has read the
    /// slot's previous timings if it wants them.
    pub unsafe fn begin_frame(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        self.check_slot(slot)?;
        self.in_flight[slot] = false;
        for r in &mut self.retired {
            r.pending[slot] = false;
        }
        self.retired.retain(|r| r.pending.iter().any(|p| *p));
        if self.committed.view_range[slot] {
            // The slot's last frame completed: what it saw places the levels from now on.
            if let Some(pass) = &self.gpu.view_range {
                self.gpu.seen = Some(pass.read(slot)?);
            }
            self.committed.view_range[slot] = false;
        }
        self.live = self.committed.clone();
        self.open = Some(OpenFrame {
            slot,
            cmd,
            timed: 0,
            queried: None,
        });
        self.gpu.timestamps[slot].reset(cmd);
        Ok(())
    }

    /// Says that the open frame of `slot` was submitted: the state it leaves (static cache
    /// built, tracked accesses, latest slicemap) becomes the module's, and the slot is in
    /// flight until the host begins it again.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when no frame is open in `slot`.
    pub fn frame_submitted(&mut self, slot: usize) -> Result<()> {
        match self.open {
            Some(open) if open.slot == slot => {
                self.committed = self.live.clone();
                self.in_flight[slot] = true;
                self.open = None;
                // Static changes every level's slabs already hold are not needed again.
                let oldest = self
                    .committed
                    .levels
                    .iter()
                    .filter_map(|t| t.static_built.map(|(g, _)| g))
                    .min()
                    .unwrap_or(self.static_generation);
                self.static_log.prune(oldest);
                Ok(())
            }
            _ => Err(Error::InvalidArgument(format!(
                "frame_submitted({slot}) without a frame open in slot {slot} (begin_frame first)"
            ))),
        }
    }

    /// Discards the open frame of `slot` (a swapchain out of date, a frame the host throws
    /// away): nothing it recorded becomes the module's, and [`Self::frame_submitted`] for it is
    /// an error. The slot counts as in flight until it is begun again, in case the host
    /// submits the command buffer anyway: objects retired meanwhile wait for it.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when no frame is open in `slot`.
    pub fn discard_frame(&mut self, slot: usize) -> Result<()> {
        match self.open {
            Some(open) if open.slot == slot => {
                self.live = self.committed.clone();
                self.in_flight[slot] = true;
                self.open = None;
                Ok(())
            }
            _ => Err(Error::InvalidArgument(format!(
                "discard_frame({slot}) without a frame open in slot {slot}"
            ))),
        }
    }

    /// The slot of the frame opened by [`Self::begin_frame`] and not yet marked submitted.
    pub fn open_slot(&self) -> Option<usize> {
        self.open.map(|o| o.slot)
    }

    /// Whether to time `pass` now: the first time it is recorded in the open frame.
    fn first_record_of(&mut self, pass: Pass) -> bool {
        let bit = 1 << pass as u32;
        match &mut self.open {
            Some(open) if open.timed & bit == 0 => {
                open.timed |= bit;
                true
            }
            _ => false,
        }
    }

    /// The open frame must be `slot`'s (any slot: `None`) and recorded into `cmd`.
    pub(super) fn check_open(&self, cmd: vk::CommandBuffer, slot: Option<usize>) -> Result<usize> {
        match self.open {
            Some(open) if open.cmd == cmd && slot.is_none_or(|s| s == open.slot) => Ok(open.slot),
            Some(open) => Err(Error::InvalidArgument(format!(
                "the open frame is slot {} in another command buffer or slot: record into the command buffer and slot given to begin_frame",
                open.slot
            ))),
            None => Err(Error::InvalidArgument(
                "no frame open: call begin_frame before recording".into(),
            )),
        }
    }

    /// Voxelizes the dynamic objects into the slot's slabs, and the static ones into the cached
    /// slabs when they changed, at every level; cascade levels first follow the camera
    /// ([`Self::set_camera_position`]), their static slabs voxelizing only the columns a move
    /// uncovered. Touches only the module's own images and reads the objects' buffers.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer.
    ///
    /// # Safety
    /// `cmd` is the command buffer given to [`Self::begin_frame`], still recording, outside any
    /// render pass instance; if submitted, it goes to a queue of the context's queue family,
    /// after the frames recorded before it, and the objects' buffers stay alive and unchanged
    /// until it completes.
    pub unsafe fn record_voxelize(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        self.check_open(cmd, Some(slot))?;
        let generation = self.static_generation;
        let dynamics = self.dynamic_draws();
        let timed = self.first_record_of(Pass::Voxelize);
        let camera = self.camera.unwrap_or_else(|| self.desc.bounds.centre());
        let ahead = self.camera_ahead;
        let statics = &self.statics;
        let static_count = statics.len();
        let g = &mut self.gpu;
        let cascade = &g.cascade;
        // What each level voxelizes this frame, decided before anything is recorded.
        let mut plans = Vec::new();
        for (l, tracked) in self.live.levels.iter().enumerate() {
            let level = l as u32;
            let previous = tracked.static_built.map(|(_, p)| p);
            // Windows lead the camera by a share of their size along the view (see
            // `AoModule::set_camera_view`).
            let lead = ahead * cascade.dims()[0] as f64 * cascade.voxel(level);
            // A surface has the level to itself this many voxels inside its window's border:
            // the blend band, the 2R its AO reads, and two.
            let band = cascade.blend_band_voxels() as f64;
            let reach =
                band + (2.0 * self.desc.voxels_per_radius / (1u64 << level) as f64).ceil() + 2.0;
            let seen = g.seen.as_ref().map(|s| (&s[l], reach as i64));
            let placement = cascade.place(level, camera + lead, previous, seen);
            let static_rects = match tracked.static_built {
                Some((built, p)) if built == generation => cascade.band(p, placement),
                // The columns uncovered by a scroll and those the static changes since touched.
                Some((built, p)) => match self.static_log.since(built) {
                    Some(boxes) => {
                        let mut rects = cascade.band(p, placement);
                        rects.extend(boxes.map(|b| cascade.box_columns(level, placement, b)));
                        cascade.cover(placement, rects)
                    }
                    None => vec![cascade.columns(placement)],
                },
                None => vec![cascade.columns(placement)],
            };
            let static_regions = (!static_rects.is_empty()).then(|| {
                regions(
                    cascade,
                    level,
                    placement,
                    &static_rects,
                    statics.places(),
                    Some(statics.index()),
                )
            });
            let whole = [cascade.columns(placement)];
            let dynamic_regions = regions(cascade, level, placement, &whole, &dynamics, None);
            // A single grid voxelizes its slot's slabs every frame, as it always has; a cascade
            // level only when dynamic objects reach it.
            let any_dynamic = dynamic_regions.iter().any(|r| !r.draws.is_empty());
            let voxelize_dynamic = !cascade.scrolls() || any_dynamic || tracked.dynamic[slot];
            plans.push((
                placement,
                static_regions,
                voxelize_dynamic.then_some(dynamic_regions),
                any_dynamic,
            ));
        }
        for (level, plan) in g.levels.iter_mut().zip(&plans) {
            if let Some(s) = &plan.1 {
                level.voxelize.prepare(s, &level.static_slabs)?;
            }
            if let Some(d) = &plan.2 {
                level.voxelize.prepare(d, &level.slots[slot].slabs)?;
            }
        }

        let _label = self.ctx.label(cmd, "slicemap-ao voxelize");
        let timestamps = &g.timestamps[slot];
        if timed {
            timestamps.begin(cmd, Pass::Voxelize as u32);
        }
        for (l, (level, (placement, static_regions, dynamic_regions, any_dynamic))) in
            g.levels.iter().zip(plans).enumerate()
        {
            let tracked = &mut self.live.levels[l];
            if let Some(regions) = static_regions {
                let _label = self.ctx.label(cmd, "static objects");
                tracked.static_access = level.voxelize.record(
                    cmd,
                    &regions,
                    &level.static_slabs,
                    tracked.static_access,
                )?;
                tracked.static_count = static_count;
                tracked.static_built = Some((generation, placement));
            }
            if let Some(regions) = dynamic_regions {
                let _label = self.ctx.label(cmd, "dynamic objects");
                tracked.slabs[slot] = level.voxelize.record(
                    cmd,
                    &regions,
                    &level.slots[slot].slabs,
                    tracked.slabs[slot],
                )?;
                tracked.dynamic[slot] = any_dynamic;
            }
            tracked.placement[slot] = Some(placement);
        }
        if timed {
            timestamps.end(cmd, Pass::Voxelize as u32);
        }
        if let Some(p) = self.live.levels[0].placement[slot] {
            g.grid = g.cascade.window(0, p);
        }
        Ok(())
    }

    /// Repacks the union of the slot's slabs and the static slabs into the slot's slicemap, at
    /// every level, which the next [`Self::record_ao`] (of any slot) reads.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer, or
    /// before this slot's first [`Self::record_voxelize`].
    ///
    /// # Safety
    /// As [`Self::record_voxelize`].
    pub unsafe fn record_repack(&mut self, cmd: vk::CommandBuffer, slot: usize) -> Result<()> {
        self.check_open(cmd, Some(slot))?;
        if self.live.levels[0].placement[slot].is_none() {
            return Err(Error::InvalidArgument(
                "record_repack before this slot's first record_voxelize".into(),
            ));
        }
        let timed = self.first_record_of(Pass::Repack);
        let d = &self.ctx.device;
        let g = &self.gpu;
        let _label = self.ctx.label(cmd, "slicemap-ao repack");
        let mut images = Vec::new();
        let mut buffers = Vec::new();
        for (level, t) in g.levels.iter().zip(&self.live.levels) {
            let s = &level.slots[slot];
            // Voxel writes (raster or merge) complete before repack reads the slabs.
            images.push(barrier::image(
                s.slabs.handle(),
                s.slabs.range(),
                t.slabs[slot],
                Access::ComputeStorageRead,
                false,
            ));
            images.push(barrier::image(
                level.static_slabs.handle(),
                level.static_slabs.range(),
                t.static_access,
                Access::ComputeStorageRead,
                false,
            ));
            // The slicemap is overwritten only after its last readers (an earlier AO pass).
            buffers.push(barrier::buffer(
                s.slicemap.handle(),
                t.slicemap[slot],
                Access::ComputeStorageWrite,
            ));
        }
        let timestamps = &g.timestamps[slot];
        // Begun before the barrier: lavapipe resolves a timestamp with the next batch it
        // flushes, and a barrier flushes; after it, the begin would be resolved only once the
        // dispatches (which run at once) are done, and the pass would read about 0 ms.
        if timed {
            timestamps.begin(cmd, Pass::Repack as u32);
        }
        barrier::record(d, cmd, &images, &buffers);
        for (l, (level, t)) in g.levels.iter().zip(&mut self.live.levels).enumerate() {
            let sources = RepackSources {
                frame: !g.cascade.scrolls() || t.dynamic[slot],
                statics: t.static_count > 0,
            };
            // A cascade level whose slicemap holds its static slabs as they were before a
            // scroll, with nothing dynamic then or now: only the uncovered band changed.
            let band = match (t.repacked[slot], t.static_built) {
                (Some((g0, p0)), Some((g1, p1)))
                    if g.cascade.scrolls() && g0 == g1 && !t.dynamic[slot] =>
                {
                    Some(
                        g.cascade
                            .band(p0, p1)
                            .into_iter()
                            .flat_map(|r| g.cascade.pieces(l as u32, p1, r))
                            .collect::<Vec<_>>(),
                    )
                }
                _ => None,
            };
            match band {
                Some(pieces) => {
                    for piece in pieces {
                        level
                            .repack
                            .record_columns(cmd, slot, sources, piece.offset, piece.extent);
                    }
                }
                None => level.repack.record(cmd, slot, sources),
            }
            t.repacked[slot] = if g.cascade.scrolls() && !t.dynamic[slot] {
                t.static_built
            } else {
                None
            };
        }
        if timed {
            timestamps.end(cmd, Pass::Repack as u32);
        }
        for t in &mut self.live.levels {
            t.slabs[slot] = Access::ComputeStorageRead;
            t.slicemap[slot] = Access::ComputeStorageWrite;
            t.static_access = Access::ComputeStorageRead;
        }
        self.live.latest_slicemap = Some(slot);
        Ok(())
    }

    /// Records the AO of one view from the host's depth and normal images and the latest
    /// repacked slicemap (at half resolution and for the cosine estimator: the AO pass, then
    /// the upsample of its samples). May be recorded
    /// several times in one frame (several views, each into its own target); the timings are
    /// those of the first.
    ///
    /// On entry the host's depth and normal images must be in the layouts `inputs` names, with
    /// their writes made visible to FRAGMENT_SHADER reads (SHADER_SAMPLED_READ) by the host's
    /// barrier. `target`: `None` writes the slot's own AO image ([`Self::ao_image`]); a host
    /// image ([`AoTarget`]: the module's output format and size, COLOR_ATTACHMENT usage, and
    /// STORAGE at half resolution and for the cosine estimator, checked) must be in
    /// COLOR_ATTACHMENT_OPTIMAL with earlier
    /// accesses ordered before COLOR_ATTACHMENT_OUTPUT.
    /// On exit the target holds colour-attachment writes (COLOR_ATTACHMENT_OUTPUT,
    /// COLOR_ATTACHMENT_WRITE) in COLOR_ATTACHMENT_OPTIMAL, and the host's images are as they were.
    /// (Then the upsample, a compute pass, writes the target in GENERAL between two barriers of
    /// the module's, which also make the depth image visible to it.)
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer, before
    /// any repack, for a view-projection matrix that is not invertible (NaN or infinite
    /// entries included), or for a target of another format, size, or without COLOR_ATTACHMENT
    /// usage (and STORAGE at half resolution and for the cosine estimator), or input layouts
    /// a sampler cannot read ([`AoInputs::check_layouts`]).
    ///
    /// # Safety
    /// As [`Self::record_voxelize`]; and `inputs.depth`, `inputs.normal` and `target` are
    /// valid views of the context's device, of images in the layouts and states described
    /// above, whose formats match `inputs` (and for `target` the module's output format and
    /// size), alive until the command buffer completes.
    pub unsafe fn record_ao(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<&AoTarget>,
    ) -> Result<()> {
        self.record_ao_variant(cmd, slot, inputs, target, false)
    }

    /// Like [`Self::record_ao`] with the instrumented AO shader, which counts its slicemap
    /// texel loads: once the frame has completed, [`Self::load_count`] holds them (one counter
    /// for the module: at most one counting frame in flight). For profiling, not every frame;
    /// needs [`ModuleDesc::count_loads`](super::ModuleDesc::count_loads).
    ///
    /// # Errors
    /// As [`Self::record_ao`]; and without `count_loads`.
    ///
    /// # Safety
    /// As [`Self::record_ao`].
    pub unsafe fn record_ao_counting_loads(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<&AoTarget>,
    ) -> Result<()> {
        self.record_ao_variant(cmd, slot, inputs, target, true)
    }

    /// The loads the last counting frame made ([`Self::record_ao_counting_loads`]); read after
    /// it completed.
    pub fn load_count(&self) -> Result<LoadCount> {
        self.gpu.screen.ao.load_count()
    }

    /// The last counting frame's record per AO-pass pixel: the sphere's centre in voxels and
    /// 1 + its loads (zeros where nothing was sampled), to check against
    /// [`analytic_loads`](crate::passes::ao::analytic_loads).
    pub fn load_records(&self) -> Result<Vec<[f32; 4]>> {
        self.gpu.screen.ao.load_records()
    }

    fn record_ao_variant(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        inputs: &AoInputs,
        target: Option<&AoTarget>,
        count: bool,
    ) -> Result<()> {
        self.check_open(cmd, Some(slot))?;
        inputs.check_layouts()?;
        let writes_samples = self.gpu.screen.upsample.is_some();
        if let Some(t) = target {
            let d = &self.desc;
            let extent = vk::Extent2D {
                width: d.width,
                height: d.height,
            };
            let mut usage = vk::ImageUsageFlags::COLOR_ATTACHMENT;
            if writes_samples {
                usage |= vk::ImageUsageFlags::STORAGE;
            }
            t.check(d.output_format, extent, usage)?;
        }
        let host_target = target;
        let target = target.map(|t| t.view);
        let source = self.live.latest_slicemap.ok_or_else(|| {
            Error::InvalidArgument("record_ao before any record_repack: no slicemap yet".into())
        })?;
        let timed = self.first_record_of(Pass::Ao);
        let d = &self.ctx.device;
        let _label = self.ctx.label(cmd, "slicemap-ao ao");
        let mut barriers = Vec::new();
        let mut buffers = Vec::new();
        let g = &mut self.gpu;
        #[cfg(test)]
        let skipped = self.skip_barrier == Some(SkipBarrier::RepackToAo);
        #[cfg(not(test))]
        let skipped = false;
        for (level, t) in g.levels.iter().zip(&self.live.levels) {
            let src_access = t.slicemap[source];
            if src_access != Access::ShaderTexelRead && !skipped {
                // Repack's writes complete before AO fetches them (texel-buffer reads), and
                // are visible to the host shaders' queries after it.
                buffers.push(barrier::buffer(
                    level.slots[source].slicemap.handle(),
                    src_access,
                    Access::ShaderTexelRead,
                ));
            }
        }
        let images = &g.screen.images[slot];
        let a = self.live.slots[slot];
        // What writes the output: the AO pass, or from its samples the upsample (compute).
        let output_write = if writes_samples {
            Access::ComputeStorageWrite
        } else {
            Access::ColorAttachmentWrite
        };
        // The output image, its subresource and its state: the slot's own, or the host's
        // (handed in as a colour attachment).
        let (output_image, output_range, output_before) = match host_target {
            Some(t) => (t.image, t.range, Access::ColorAttachmentWrite),
            None => (images.ao.handle(), images.ao.range(), a.ao),
        };
        if target.is_none() || writes_samples {
            // The output is overwritten after its last reader or writer (a readback, this
            // frame's AO of another view, the host's earlier colour-attachment accesses).
            barriers.push(barrier::image(
                output_image,
                output_range,
                output_before,
                output_write,
                true,
            ));
        }
        let bent_target = match &images.bent {
            Some(bent) if !count => {
                // The bent normals are overwritten after their last reader (e.g. a readback).
                barriers.push(barrier::image(
                    bent.handle(),
                    bent.range(),
                    a.bent,
                    Access::ColorAttachmentWrite,
                    true,
                ));
                Some(bent.view())
            }
            _ => None,
        };
        if let Some(samples) = &images.samples {
            // The samples are overwritten after the last upsample read them.
            barriers.push(barrier::image(
                samples.handle(),
                samples.range(),
                a.samples,
                Access::ColorAttachmentWrite,
                true,
            ));
        }
        barrier::record(d, cmd, &barriers, &buffers);
        let output = target.unwrap_or(images.ao.view());
        let ao_target = images.samples.as_ref().map_or(output, |h| h.view());
        let timestamps = &g.timestamps[slot];
        if timed {
            timestamps.begin(cmd, Pass::Ao as u32);
        }
        let views = level_views(g, &self.live, source);
        let cascade = &g.cascade;
        let band = cascade.blend_band_voxels();
        if cascade.scrolls() && count {
            g.screen
                .ao
                .record_cascade_counting_loads(cmd, slot, &views, band, inputs, ao_target)?;
        } else if cascade.scrolls() {
            g.screen
                .ao
                .record_cascade(cmd, slot, &views, band, inputs, ao_target, bent_target)?;
        } else if count {
            g.screen.ao.record_counting_loads(
                cmd,
                slot,
                &views[0].grid,
                inputs,
                views[0].slicemap,
                ao_target,
            )?;
        } else {
            g.screen.ao.record(
                cmd,
                slot,
                &views[0].grid,
                inputs,
                views[0].slicemap,
                ao_target,
                bent_target,
            )?;
        }
        if timed {
            timestamps.end(cmd, Pass::Ao as u32);
        }
        if let (Some(samples), Some(upsample)) = (&images.samples, &mut g.screen.upsample) {
            let _label = self.ctx.label(cmd, "slicemap-ao upsample");
            barrier::record_with_memory(
                d,
                cmd,
                // The host's depth image, visible to the AO pass by the host's barrier, is read
                // by the upsample after it: made visible to compute reads too (it stays in the
                // host's layout).
                &[barrier::memory(
                    Access::FragmentSampledRead,
                    Access::ComputeSampledRead,
                )],
                // The samples are written before the upsample reads them.
                &[barrier::image(
                    samples.handle(),
                    samples.range(),
                    Access::ColorAttachmentWrite,
                    Access::ComputeSampledRead,
                    false,
                )],
                &[],
            );
            if timed {
                timestamps.begin(cmd, Pass::Upsample as u32);
            }
            upsample.record(cmd, slot, &views[0].grid, inputs, samples.view(), output)?;
            if timed {
                timestamps.end(cmd, Pass::Upsample as u32);
            }
            barrier::record_with_memory(
                d,
                cmd,
                // The upsample's reads of the host's depth image are ordered before the
                // fragment stage, where the host's next barrier on that image starts (it waits
                // for the module's reads there, as for the AO pass's).
                &[barrier::memory(
                    Access::ComputeSampledRead,
                    Access::FragmentSampledRead,
                )],
                // The output leaves as the AO pass leaves it without samples: written as a
                // colour attachment (the upsample's writes ordered before that stage).
                &[barrier::image(
                    output_image,
                    output_range,
                    Access::ComputeStorageWrite,
                    Access::ColorAttachmentWrite,
                    false,
                )],
                &[],
            );
            self.live.slots[slot].samples = Access::ComputeSampledRead;
        }
        if let (Some(pass), true, false) = (&mut g.view_range, timed, count) {
            let _label = self.ctx.label(cmd, "slicemap-ao view range");
            // The host's depth image, visible to the AO pass by the host's barrier, is read by
            // the view range after it: made visible to compute reads too.
            barrier::record_with_memory(
                d,
                cmd,
                &[barrier::memory(
                    Access::FragmentSampledRead,
                    Access::ComputeSampledRead,
                )],
                &[],
                &[],
            );
            timestamps.begin(cmd, Pass::ViewRange as u32);
            let eye = inputs.view.inverse().transform_point3(glam::DVec3::ZERO);
            let dims = cascade.dims();
            let levels: Vec<LevelColumns> = (0..cascade.levels())
                .zip(&self.live.levels)
                .map(|(l, t)| {
                    let placed = t.placement[source];
                    let p = placed.unwrap_or(Placement { start: [0; 3] });
                    LevelColumns {
                        start: [p.start[0], p.start[1]],
                        bins: cascade.bins(l),
                        cells: cascade.cells(l, eye),
                        slices: placed.map_or([i64::MIN, i64::MAX], |p| {
                            [p.start[2], p.start[2] + dims[2] as i64]
                        }),
                    }
                })
                .collect();
            let extent = vk::Extent2D {
                width: self.desc.width,
                height: self.desc.height,
            };
            let grid0 = cascade.level_shape(0);
            pass.record(
                cmd,
                slot,
                &grid0,
                cascade.coarse_offset(),
                inputs,
                [dims[0], dims[1]],
                &levels,
                extent,
            )?;
            timestamps.end(cmd, Pass::ViewRange as u32);
            barrier::record_with_memory(
                d,
                cmd,
                // The view range's reads of the host's depth image are ordered before the
                // fragment stage, where the host's next barrier on that image starts.
                &[barrier::memory(
                    Access::ComputeSampledRead,
                    Access::FragmentSampledRead,
                )],
                &[],
                // Its writes are made available to the host's reads once the frame completed.
                &[barrier::buffer(
                    pass.buffer(slot),
                    Access::ComputeStorageReadWrite,
                    Access::HostRead,
                )],
            );
            self.live.view_range[slot] = true;
        }
        for t in &mut self.live.levels {
            t.slicemap[source] = Access::ShaderTexelRead;
        }
        if target.is_none() {
            self.live.slots[slot].ao = Access::ColorAttachmentWrite;
        }
        if bent_target.is_some() {
            self.live.slots[slot].bent = Access::ColorAttachmentWrite;
        }
        Ok(())
    }

    /// The AO pass's output size: the samples' when it writes samples.
    #[cfg(feature = "tooling")]
    pub(crate) fn ao_sample_size(&self) -> (u32, u32) {
        crate::passes::ao::AoPass::output_size(self.gpu.screen.ao.desc())
    }

    /// The slot's AO image (the module's output format); see [`Self::record_ao`] for its state.
    pub fn ao_image(&self, slot: usize) -> Result<AoTarget> {
        self.check_slot(slot)?;
        Ok(AoTarget::of(&self.gpu.screen.images[slot].ao))
    }

    /// The slot's bent-normal image ([`ModuleDesc::bent_normal_format`](super::ModuleDesc::bent_normal_format)),
    /// `None` when the module writes none. After [`Self::record_ao`] it holds colour-attachment
    /// writes (COLOR_ATTACHMENT_OUTPUT, COLOR_ATTACHMENT_WRITE) in COLOR_ATTACHMENT_OPTIMAL;
    /// frames recorded with [`Self::record_ao_counting_loads`] leave it as it was.
    pub fn bent_normal_image(&self, slot: usize) -> Result<Option<AoTarget>> {
        self.check_slot(slot)?;
        Ok(self.gpu.screen.images[slot].bent.as_ref().map(AoTarget::of))
    }

    /// Records a copy of the slot's bent-normal image into `buffer` from byte `offset` on
    /// (texels of the module's bent-normal format, rows top first, tightly packed), in the open
    /// frame. Its contents are visible to host reads once the frame completed.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer, when
    /// the module writes no bent normals, when `size` is less than the image's bytes, or for an
    /// `offset` that is not a multiple of the texel size.
    ///
    /// # Safety
    /// As [`Self::record_voxelize`]; and `buffer` is the device's, has TRANSFER_DST usage,
    /// holds `size` bytes from `offset` and lives until the frame completes.
    pub unsafe fn record_bent_normal_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        size: vk::DeviceSize,
    ) -> Result<()> {
        let copy = (buffer, offset, size);
        unsafe { self.record_slot_image_readback(cmd, slot, SlotImage::Bent, copy) }
    }

    /// Timings of the slot's last frame, without waiting: read them once the host knows that
    /// frame completed (a frame later), before recording into the slot again. After
    /// [`Self::set_radius`] every slot's timings read `None` until a frame recorded after it
    /// completed (the timestamp queries are rebuilt with the grid); [`Self::resize`] keeps
    /// them.
    pub fn timings(&self, slot: usize) -> Result<PassTimings> {
        self.check_slot(slot)?;
        let pool = &self.gpu.timestamps[slot];
        let ticks = pool.ticks()?;
        let mut t = PassTimings::default();
        for (i, tick) in ticks.iter().enumerate().take(Pass::COUNT) {
            t.ticks[i] = *tick;
            t.millis[i] = tick.map(|tk| pool.millis(tk));
        }
        Ok(t)
    }

    /// Records a copy of the slot's AO image into `buffer` from byte `offset` on (R8 or R16
    /// texels, rows top first, tightly packed), in the open frame. Its contents are visible to
    /// host reads once the frame completed.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame of this slot and command buffer, when
    /// `size` is less than the image's bytes, or for an `offset` that is not a multiple of the
    /// texel size.
    ///
    /// # Safety
    /// As [`Self::record_bent_normal_readback`].
    pub unsafe fn record_ao_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        size: vk::DeviceSize,
    ) -> Result<()> {
        let copy = (buffer, offset, size);
        unsafe { self.record_slot_image_readback(cmd, slot, SlotImage::Ao, copy) }
    }

    /// Records a copy of the slot's AO samples (RGBA32F: AO, then the sample's plane; before
    /// the upsample and before the multi-bounce fit) into `buffer` from byte `offset` on, for
    /// the standalone host's checks. The module must write samples.
    ///
    /// # Safety
    /// As [`Self::record_ao_readback`].
    #[cfg(feature = "tooling")]
    pub(crate) unsafe fn record_samples_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        size: vk::DeviceSize,
    ) -> Result<()> {
        let copy = (buffer, offset, size);
        unsafe { self.record_slot_image_readback(cmd, slot, SlotImage::Samples, copy) }
    }

    /// Records a copy of one of the slot's images into `copy`'s buffer (from its offset, at
    /// least its size), ordered after the image's last access, which becomes the copy.
    ///
    /// # Errors
    /// As [`Self::record_ao_readback`]; [`Error::InvalidArgument`] when the module has no
    /// such image.
    ///
    /// # Safety
    /// As [`Self::record_ao_readback`].
    unsafe fn record_slot_image_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        which: SlotImage,
        (buffer, offset, size): (vk::Buffer, vk::DeviceSize, vk::DeviceSize),
    ) -> Result<()> {
        self.check_open(cmd, Some(slot))?;
        let images = &self.gpu.screen.images[slot];
        let access = &mut self.live.slots[slot];
        let (name, image, last, missing) = match which {
            SlotImage::Ao => ("AO", Some(&images.ao), &mut access.ao, ""),
            SlotImage::Bent => (
                "bent-normal",
                images.bent.as_ref(),
                &mut access.bent,
                "the module was built without bent normals",
            ),
            SlotImage::Samples => (
                "samples",
                images.samples.as_ref(),
                &mut access.samples,
                "the AO pass writes no samples in this configuration",
            ),
        };
        let image = image.ok_or_else(|| Error::InvalidArgument(missing.into()))?;
        check_readback(name, image, offset, size)?;
        *last = unsafe { image.record_copy_to_buffer(cmd, *last, buffer, offset) };
        Ok(())
    }

    /// Records a copy of the latest repacked slicemap into `buffer` from byte `offset` on
    /// (layer after layer, rows of 16-byte texels in the module's [`SlicemapLayout`](crate::SlicemapLayout)), for
    /// checks and debugging, in the open frame: level 0's for a cascade (see
    /// [`Self::record_level_slicemap_readback`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without an open frame in `cmd`, before any repack, or when
    /// `size` is less than the slicemap's bytes.
    ///
    /// # Safety
    /// As [`Self::record_bent_normal_readback`].
    pub unsafe fn record_slicemap_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        size: vk::DeviceSize,
    ) -> Result<()> {
        unsafe { self.record_level_slicemap_readback(cmd, 0, buffer, offset, size) }
    }

    /// Like [`Self::record_slicemap_readback`] for one cascade level. A level's storage is
    /// toroidal: lattice column g is at column g mod n (see [`Cascade`](crate::Cascade)).
    ///
    /// # Errors
    /// As [`Self::record_slicemap_readback`]; and for a level out of range.
    ///
    /// # Safety
    /// As [`Self::record_voxelize`].
    pub unsafe fn record_level_slicemap_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        level: usize,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        size: vk::DeviceSize,
    ) -> Result<()> {
        self.check_open(cmd, None)?;
        let slot = self
            .live
            .latest_slicemap
            .ok_or_else(|| Error::InvalidArgument("no slicemap yet: record_repack first".into()))?;
        let l = self.gpu.levels.get(level).ok_or_else(|| {
            Error::InvalidArgument(format!(
                "level {level} out of range ({} levels)",
                self.gpu.levels.len()
            ))
        })?;
        let s = &l.slots[slot];
        let t = &mut self.live.levels[level];
        t.slicemap[slot] = unsafe {
            s.slicemap
                .record_copy_to(cmd, t.slicemap[slot], buffer, offset, size)?
        };
        Ok(())
    }
}

/// The slot's images a readback copies.
#[derive(Debug, Clone, Copy)]
enum SlotImage {
    Ao,
    Bent,
    #[cfg_attr(not(feature = "tooling"), allow(dead_code))]
    Samples,
}

/// A readback of `image` needs room for every texel, at an offset of whole texels.
fn check_readback(
    what: &str,
    image: &Image,
    offset: vk::DeviceSize,
    size: vk::DeviceSize,
) -> Result<()> {
    let need = image.byte_size();
    if size < need {
        return Err(Error::InvalidArgument(format!(
            "{what} readback needs {need} bytes, got {size}"
        )));
    }
    if offset % image.texel_bytes() != 0 {
        return Err(Error::InvalidArgument(format!(
            "{what} readback offset {offset} is not a multiple of the texel size, {} bytes",
            image.texel_bytes()
        )));
    }
    Ok(())
}

/// Every level's latest slicemap as the AO pass and the queries read it: the window it holds,
/// its texel view, where the window starts in its toroidal storage; `source`: the slot whose
/// slicemaps were repacked last.
pub(super) fn level_views(gpu: &Gpu, tracked: &Tracked, source: usize) -> Vec<CascadeLevelView> {
    let cascade = &gpu.cascade;
    gpu.levels
        .iter()
        .zip(&tracked.levels)
        .enumerate()
        .map(|(l, (level, t))| {
            let placement = t.placement[source].unwrap_or(Placement { start: [0; 3] });
            CascadeLevelView {
                grid: cascade.window(l as u32, placement),
                slicemap: level.slots[source].slicemap.texel_view(),
                storage_offset: cascade.storage_offset(placement),
                open_sides: cascade.open_sides(l as u32, placement),
            }
        })
        .collect()
}
