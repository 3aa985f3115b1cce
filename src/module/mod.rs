//! `AoModule`: the engine-facing module. It owns the slicemap (grid, passes, per-frame
//! resources) and records its passes into command buffers the host hands in; it never submits,
//! waits or creates command buffers on the per-frame path.
//!
//! # Frames in flight
//! Per-frame resources live in `frames_in_flight` slots: the frame's slabs (moving objects),
//! the repacked bytes, the AO image and a timestamp query pool. The host records frame N+1
//! into another slot while frame N executes; before recording into a slot again it must have
//! waited for that slot's previous submission (as it does for its own per-frame resources).
//! All slots are used on one queue: barriers order accesses across frames in submission order.
//!
//! # Static and dynamic objects
//! Static objects are voxelized once into cached slabs, again only when one of them is added,
//! moved or removed; dynamic objects are voxelized every frame into the slot's slabs. The
//! repack takes the union of both.
//!
//! # Recording a frame
//! [`AoModule::record_frame`] records everything. A host may instead record
//! [`AoModule::begin_frame`] and then any of [`AoModule::record_voxelize`],
//! [`AoModule::record_repack`], [`AoModule::record_ao`] (for instance only the AO, reusing
//! the last frame's voxels). Each is recorded outside any render pass instance.
//!
//! Nothing is submitted or waited on while recording. What a frame is the first to need is
//! created then: a pipeline for a new vertex position format or normal encoding, a descriptor
//! set for a new surface vertex buffer, and the overlap merge stage the first time objects
//! overlap (its scratch slab image is the one GPU allocation recording can make). A host that
//! wants no such first-use cost mid-game records one frame of its scene at load time.

use crate::bounds::{overlap_layers, Aabb};
use crate::error::{Error, Result};
use crate::grid::{GridLimits, SliceGrid};
use crate::passes::ao::{AoInputs, AoPass};
use crate::passes::repack::{RepackPass, RepackSources};
use crate::passes::voxelize::{MeshRef, VoxelDraw, VoxelizePass, POSITION_FORMATS};
use crate::passes::voxelize_surface::check_surface_mesh;
use crate::vk::barrier::{self, Access};
use crate::vk::resources::{Buffer, Image, ImageDesc};
use crate::vk::timestamps::TimestampPool;
use crate::vk::Context;
use ash::vk;
use glam::DMat4;
use std::sync::Arc;

/// How to build the module.
#[derive(Debug, Clone, Copy)]
pub struct ModuleDesc {
    /// The world box the grid covers (padded by `radius` on every side). Geometry outside it
    /// is ignored, column by column.
    pub bounds: Aabb,
    /// Tangent-sphere radius R, world units.
    pub radius: f64,
    /// Voxels per R (the paper's choice: 4).
    pub voxels_per_radius: f64,
    /// Width of the AO image in pixels (and of the host's depth and normal images).
    pub width: u32,
    /// Height of the AO image in pixels (and of the host's depth and normal images).
    pub height: u32,
    /// Format of the AO image: one of [`AO_FORMATS`](crate::passes::ao::AO_FORMATS) (R8_UNORM or
    /// R16_UNORM).
    pub output_format: vk::Format,
    /// Number of frame slots (1 to 8): how many frames the host may have recorded or executing at
    /// once. Each slot has its own slabs, repacked bytes, AO image and timestamp pool.
    pub frames_in_flight: usize,
}

/// Whether an object is cached in the static slabs or voxelized every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Voxelized once into the cached static slabs; voxelized again (with every other static
    /// object) only after a static object is added, moved or removed.
    Static,
    /// Voxelized every frame into the frame slot's slabs.
    Dynamic,
}

/// One object of the host's scene: a closed solid.
#[derive(Debug, Clone)]
pub struct ObjectDesc {
    /// For error messages.
    pub name: String,
    /// The mesh's triangles in the host's buffers, read in place each time the object is voxelized:
    /// the buffers must stay alive, unchanged in layout, while the object is in the module.
    pub mesh: MeshRef,
    /// Object to world, in f64.
    pub world_from_object: DMat4,
    /// The mesh's box in object space (for overlap detection).
    pub bounds: Aabb,
    /// Whether the object is cached in the static slabs or voxelized every frame.
    pub motion: Motion,
    /// Voxelize as a surface (the voxels its triangles meet, OR-ed) rather than as a closed
    /// solid (XOR fill): for open meshes, and solids thinner than a voxel. Surface meshes must
    /// be non-indexed with R32G32B32(A32)_SFLOAT positions, in a buffer that also has
    /// STORAGE_BUFFER usage (see [`crate::passes::voxelize_surface`]).
    pub surface: bool,
}

/// Handle of an object in one [`AoModule`], returned by [`AoModule::add_object`]; ids are not
/// reused within a module.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ObjectId(u64);

/// The module's passes, the index of each one's timestamp pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModulePass {
    /// Voxelization of static and dynamic objects into slabs.
    Voxelize = 0,
    /// Slabs to the R8 slicemap.
    Repack = 1,
    /// The AO image from the host's depth and normals.
    Ao = 2,
}

/// Per-pass GPU times of a slot's last completed frame; `None` for a pass that was not recorded
/// in it (or has not finished yet).
#[derive(Debug, Clone, Copy, Default)]
pub struct ModuleTimings {
    /// GPU milliseconds per pass, indexed by [`ModulePass`] (`pass as usize`).
    pub millis: [Option<f64>; 3],
    /// Raw (begin, end) timestamp ticks per pass (masked to the queue's valid bits), for ordering
    /// checks.
    pub ticks: [Option<(u64, u64)>; 3],
}

impl ModuleTimings {
    /// Milliseconds of `pass`; `None` if it was not recorded in the slot's last frame or has not
    /// completed.
    pub fn get(&self, pass: ModulePass) -> Option<f64> {
        self.millis[pass as usize]
    }
}

/// A barrier that a test may leave out on purpose, to prove that synchronization validation
/// sees the hazard. Not for production use.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipBarrier {
    RepackToAo,
}

struct FrameSlot {
    slabs: Image,
    slabs_access: Access,
    bytes: Image,
    bytes_access: Access,
    ao: Image,
    ao_access: Access,
    timestamps: TimestampPool,
}

struct Object {
    desc: ObjectDesc,
    world_bounds: Aabb,
}

/// The engine-facing AO module: builds the slicemap from the host's meshes and the AO image from
/// the host's G-buffer, recording into command buffers the host owns and submits (see the
/// [module docs](self) for frames in flight and partial recording).
///
/// Everything it creates (images, pipelines, descriptor sets, query pools) is allocated from the
/// [`Context`]'s device and allocator and freed on drop; the host must have waited for every
/// submission that uses the module before dropping it.
pub struct AoModule {
    // Passes and images first: they hold the context and are destroyed before it.
    voxelize: VoxelizePass,
    repack: RepackPass,
    ao: AoPass,
    slots: Vec<FrameSlot>,
    static_slabs: Image,
    static_access: Access,
    static_dirty: bool,
    static_count: usize,
    /// The slot whose bytes were repacked last: what the AO pass reads.
    latest_bytes: Option<usize>,
    objects: Vec<(ObjectId, Object)>,
    next_id: u64,
    grid: SliceGrid,
    desc: ModuleDesc,
    #[doc(hidden)]
    pub skip_barrier: Option<SkipBarrier>,
    ctx: Arc<Context>,
}

impl AoModule {
    /// Fits the grid to `desc.bounds` and creates the passes and every slot's resources. Creates no
    /// command buffer and submits nothing.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an image size of 0 or beyond the device's raster limits, for
    /// `frames_in_flight` outside 1..=8, an output format not in
    /// [`AO_FORMATS`](crate::passes::ao::AO_FORMATS), or a bad radius or voxels per radius;
    /// [`Error::Scene`] for invalid bounds; [`Error::Grid`] when the grid needs more than 1024
    /// slices or too large a raster, or when its images would take more than 80% of the largest
    /// device-local heap; [`Error::Vulkan`] or [`Error::Memory`] when creating an object fails.
    pub fn new(ctx: &Arc<Context>, desc: &ModuleDesc) -> Result<Self> {
        Self::with_host_memory(ctx, desc, 0)
    }

    /// Like [`Self::new`], counting `host_bytes` more of the host's own images (its G-buffer)
    /// in the check that everything fits the device's memory.
    pub(crate) fn with_host_memory(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        host_bytes: u64,
    ) -> Result<Self> {
        let limits = ctx.limits();
        let max_raster = limits
            .max_image_dimension2_d
            .min(limits.max_framebuffer_width)
            .min(limits.max_framebuffer_height);
        if desc.width == 0
            || desc.height == 0
            || desc.width > max_raster
            || desc.height > max_raster
        {
            return Err(Error::InvalidArgument(format!(
                "image size {}x{} must be between 1x1 and {max_raster}x{max_raster} on this device",
                desc.width, desc.height
            )));
        }
        if desc.frames_in_flight == 0 || desc.frames_in_flight > 8 {
            return Err(Error::InvalidArgument(format!(
                "frames in flight must be 1 to 8, got {}",
                desc.frames_in_flight
            )));
        }
        let grid = SliceGrid::fit(
            &desc.bounds,
            desc.radius,
            desc.voxels_per_radius,
            GridLimits { max_raster },
        )?;
        check_memory(ctx, &grid, desc, host_bytes)?;
        let extent = vk::Extent2D {
            width: desc.width,
            height: desc.height,
        };
        let mut slots = Vec::new();
        for slot in 0..desc.frames_in_flight {
            slots.push(FrameSlot {
                slabs: VoxelizePass::create_slabs(
                    ctx,
                    &grid,
                    &format!("slicemap slabs slot {slot}"),
                )?,
                slabs_access: Access::Nothing,
                bytes: RepackPass::create_bytes(
                    ctx,
                    &grid,
                    &format!("slicemap bytes slot {slot}"),
                )?,
                bytes_access: Access::Nothing,
                ao: Image::new(
                    ctx,
                    &ImageDesc {
                        name: &format!("ambient occlusion slot {slot}"),
                        format: desc.output_format,
                        extent,
                        layers: 1,
                        usage: vk::ImageUsageFlags::COLOR_ATTACHMENT
                            | vk::ImageUsageFlags::TRANSFER_SRC
                            | vk::ImageUsageFlags::SAMPLED,
                        array: false,
                        layer_views: false,
                    },
                )?,
                ao_access: Access::Nothing,
                timestamps: TimestampPool::new(
                    ctx,
                    &format!("slicemap-ao timestamps slot {slot}"),
                    3,
                )?,
            });
        }
        let static_slabs = VoxelizePass::create_slabs(ctx, &grid, "slicemap static slabs")?;
        let pairs: Vec<(&Image, &Image)> = slots.iter().map(|s| (&s.slabs, &s.bytes)).collect();
        let repack = RepackPass::new(ctx, &grid, &static_slabs, &pairs)?;
        let ao = AoPass::new(
            ctx,
            extent,
            desc.output_format,
            desc.frames_in_flight,
            desc.voxels_per_radius as f32,
        )?;
        let voxelize = VoxelizePass::new(ctx, &grid)?;
        Ok(Self {
            voxelize,
            repack,
            ao,
            slots,
            static_slabs,
            static_access: Access::Nothing,
            static_dirty: false,
            static_count: 0,
            latest_bytes: None,
            objects: Vec::new(),
            next_id: 0,
            grid,
            desc: *desc,
            skip_barrier: None,
            ctx: ctx.clone(),
        })
    }

    /// The voxel grid fitted to [`ModuleDesc::bounds`].
    pub fn grid(&self) -> &SliceGrid {
        &self.grid
    }

    /// The description the module was built with.
    pub fn desc(&self) -> &ModuleDesc {
        &self.desc
    }

    /// The context the module records with.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// Adds an object; it is voxelized from the next [`Self::record_voxelize`] on (a static one
    /// marks the static cache for rebuilding).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the mesh's count is not a multiple of 3, its position format
    /// is not one of [`POSITION_FORMATS`], or the transform or bounds are not finite. The buffers
    /// themselves are not checked.
    pub fn add_object(&mut self, desc: ObjectDesc) -> Result<ObjectId> {
        if desc.mesh.count % 3 != 0 {
            return Err(Error::InvalidArgument(format!(
                "object '{}': {} vertices or indices is not a triangle list",
                desc.name, desc.mesh.count
            )));
        }
        if !POSITION_FORMATS.contains(&desc.mesh.position_format) {
            return Err(Error::InvalidArgument(format!(
                "object '{}': vertex position format {:?} is not one of {POSITION_FORMATS:?}",
                desc.name, desc.mesh.position_format
            )));
        }
        if desc.surface {
            check_surface_mesh(&desc.name, &desc.mesh)?;
        }
        if !desc.world_from_object.is_finite() || !desc.bounds.is_valid() {
            return Err(Error::InvalidArgument(format!(
                "object '{}': transform and bounds must be finite",
                desc.name
            )));
        }
        let id = ObjectId(self.next_id);
        self.next_id += 1;
        self.static_dirty |= desc.motion == Motion::Static;
        let world_bounds = desc.bounds.transformed(&desc.world_from_object);
        self.objects.push((id, Object { desc, world_bounds }));
        Ok(id)
    }

    /// Moves object `id` (object to world, f64) from the next [`Self::record_voxelize`] on;
    /// moving a static object rebuilds the static cache.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a non-finite transform or an unknown id.
    pub fn set_transform(&mut self, id: ObjectId, world_from_object: DMat4) -> Result<()> {
        if !world_from_object.is_finite() {
            return Err(Error::InvalidArgument(
                "object transform must be finite".into(),
            ));
        }
        let o = self.object_mut(id)?;
        o.desc.world_from_object = world_from_object;
        o.world_bounds = o.desc.bounds.transformed(&world_from_object);
        let is_static = o.desc.motion == Motion::Static;
        self.static_dirty |= is_static;
        Ok(())
    }

    /// Removes object `id`; later recordings no longer read its buffers (command buffers already
    /// recorded still do until they complete). Removing a static object rebuilds the static cache.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an unknown id.
    pub fn remove_object(&mut self, id: ObjectId) -> Result<()> {
        let i = self
            .objects
            .iter()
            .position(|(k, _)| *k == id)
            .ok_or_else(|| Error::InvalidArgument(format!("no object {id:?}")))?;
        let (_, o) = self.objects.remove(i);
        self.static_dirty |= o.desc.motion == Motion::Static;
        Ok(())
    }

    fn object_mut(&mut self, id: ObjectId) -> Result<&mut Object> {
        self.objects
            .iter_mut()
            .find(|(k, _)| *k == id)
            .map(|(_, o)| o)
            .ok_or_else(|| Error::InvalidArgument(format!("no object {id:?}")))
    }

    /// The voxelizer's draws for the objects of one motion class, with their overlap layers.
    fn draws(&self, motion: Motion) -> Vec<VoxelDraw> {
        let objects: Vec<&Object> = self
            .objects
            .iter()
            .map(|(_, o)| o)
            .filter(|o| o.desc.motion == motion)
            .collect();
        // Surfaces are OR-ed in layer 0 and take no part in the colouring.
        let solid_boxes: Vec<Aabb> = objects
            .iter()
            .filter(|o| !o.desc.surface)
            .map(|o| o.world_bounds)
            .collect();
        let mut solid_layers = overlap_layers(&solid_boxes).into_iter();
        objects
            .iter()
            .map(|o| VoxelDraw {
                mesh: o.desc.mesh,
                voxel_from_object: self.grid.voxel_from_world() * o.desc.world_from_object,
                layer: if o.desc.surface {
                    0
                } else {
                    solid_layers.next().unwrap_or(0)
                },
                surface: o.desc.surface,
            })
            .collect()
    }

    fn slot(&self, slot: usize) -> Result<&FrameSlot> {
        self.slots.get(slot).ok_or_else(|| {
            Error::InvalidArgument(format!(
                "frame slot {slot} out of range (frames in flight: {})",
                self.slots.len()
            ))
        })
    }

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
        s.timestamps.begin(cmd, ModulePass::Voxelize as u32);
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
        s.timestamps.end(cmd, ModulePass::Voxelize as u32);
        self.slots[slot].slabs_access = access;
        Ok(())
    }

    /// Repacks the union of the slot's slabs and the static slabs into the slot's bytes, which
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
                // The bytes are overwritten only after their last readers (an earlier AO pass).
                barrier::image(
                    s.bytes.image,
                    s.bytes.range(),
                    s.bytes_access,
                    Access::ComputeStorageWrite,
                    true,
                ),
            ],
            &[],
        );
        s.timestamps.begin(cmd, ModulePass::Repack as u32);
        let sources = RepackSources {
            frame: true,
            statics: self.static_count > 0,
        };
        self.repack.record(cmd, slot, sources);
        s.timestamps.end(cmd, ModulePass::Repack as u32);
        let s = &mut self.slots[slot];
        s.slabs_access = Access::ComputeStorageRead;
        s.bytes_access = Access::ComputeStorageWrite;
        self.static_access = Access::ComputeStorageRead;
        self.latest_bytes = Some(slot);
        Ok(())
    }

    /// Records the AO of one frame from the host's depth and normal images and the latest
    /// repacked slicemap.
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
        self.slot(slot)?;
        let bytes_slot = self.latest_bytes.ok_or_else(|| {
            Error::InvalidArgument("record_ao before any record_repack: no slicemap yet".into())
        })?;
        let d = &self.ctx.device;
        let _label = self.ctx.label(cmd, "slicemap-ao ao");
        let mut images = Vec::new();
        let bytes = &self.slots[bytes_slot];
        if bytes.bytes_access != Access::FragmentSampledReadGeneral
            && self.skip_barrier != Some(SkipBarrier::RepackToAo)
        {
            // Repack's byte writes complete before AO fetches them (same layout, GENERAL).
            images.push(barrier::image(
                bytes.bytes.image,
                bytes.bytes.range(),
                bytes.bytes_access,
                Access::FragmentSampledReadGeneral,
                false,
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
        barrier::record(d, cmd, &images, &[]);
        s.timestamps.begin(cmd, ModulePass::Ao as u32);
        let view = target.unwrap_or(s.ao.view);
        self.ao.record(
            cmd,
            slot,
            &self.grid,
            inputs,
            self.slots[bytes_slot].bytes.view,
            view,
        )?;
        s.timestamps.end(cmd, ModulePass::Ao as u32);
        self.slots[bytes_slot].bytes_access = Access::FragmentSampledReadGeneral;
        if target.is_none() {
            self.slots[slot].ao_access = Access::ColorAttachmentWrite;
        }
        Ok(())
    }

    /// The slot's AO image (the module's output format); see [`Self::record_ao`] for its state.
    pub fn ao_image(&self, slot: usize) -> Result<&Image> {
        Ok(&self.slot(slot)?.ao)
    }

    /// Timings of the slot's last frame, without waiting: read them once the host knows that
    /// frame completed (a frame later), before recording into the slot again.
    pub fn timings(&self, slot: usize) -> Result<ModuleTimings> {
        let pool = &self.slot(slot)?.timestamps;
        let ticks = pool.ticks()?;
        let mut t = ModuleTimings::default();
        for (i, tick) in ticks.iter().enumerate().take(3) {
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
    /// the (u, v) raster), for checks and debugging.
    pub fn record_slicemap_readback(
        &mut self,
        cmd: vk::CommandBuffer,
        buffer: &Buffer,
    ) -> Result<()> {
        let slot = self
            .latest_bytes
            .ok_or_else(|| Error::InvalidArgument("no slicemap yet: record_repack first".into()))?;
        let s = &self.slots[slot];
        let access = s.bytes.record_copy_to_buffer(cmd, s.bytes_access, buffer);
        self.slots[slot].bytes_access = access;
        Ok(())
    }
}

/// Fails early, with a clear message, when the grid's images would not fit the device.
fn check_memory(ctx: &Context, grid: &SliceGrid, desc: &ModuleDesc, host_bytes: u64) -> Result<()> {
    let (w, h) = grid.raster();
    let texels = w as u64 * h as u64;
    let slots = desc.frames_in_flight as u64;
    let slab_sets = slots + 2; // per slot, static, overlap scratch
    let need = texels * grid.attachments() as u64 * 16 * slab_sets
        + texels * grid.byte_layers() as u64 * slots
        + desc.width as u64 * desc.height as u64 * 2 * slots
        + host_bytes;
    let props = unsafe {
        ctx.instance
            .get_physical_device_memory_properties(ctx.physical_device)
    };
    let heap = props
        .memory_heaps_as_slice()
        .iter()
        .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
        .map(|h| h.size)
        .max()
        .unwrap_or(0);
    if need > heap / 10 * 8 {
        return Err(Error::Grid(format!(
            "the grid ({}x{}x{} voxels) and images need {} MiB, more than 80% of the device's {} MiB heap; use a larger radius or a smaller image",
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            need >> 20,
            heap >> 20
        )));
    }
    Ok(())
}
