//! `AoModule`: the engine-facing module (see [`AoModule`] for the frame lifecycle).

use crate::cascade::{level_bytes, Cascade, Placement};
use crate::desc::{AoScale, Estimator};
use crate::error::{Error, Result};
use crate::grid::{GridLimits, SliceGrid};
use crate::passes::ao::{AoPass, AoPassDesc, SAMPLE_FORMAT};
use crate::passes::repack::RepackPass;
use crate::passes::upsample::UpsamplePass;
use crate::passes::view_range::{Seen, ViewRangePass};
use crate::passes::voxelize::VoxelizePass;
use crate::vk::barrier::Access;
use crate::vk::resources::{Buffer, Image, ImageDesc};
use crate::vk::timestamps::TimestampPool;
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

mod frame;
mod objects;
mod query;
mod statics;
mod timings;

pub use crate::desc::{ModuleDesc, Motion, ObjectDesc};
pub use query::{QueryBindings, GLSL_INCLUDE_DIR, QUERY_STAGES};
#[cfg(feature = "tooling")]
pub(crate) use timings::median;
pub use timings::{Pass, PassTimings};

use frame::LevelSlot;
use objects::Objects;
use query::QuerySets;
use statics::{StaticDraws, StaticLog};

/// Handle of an object in one [`AoModule`](AoModule), returned by
/// [`AoModule::add_object`](AoModule::add_object); ids are not
/// reused within a module.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ObjectId(u64);

/// The engine-facing AO module: builds the slicemap from the host's meshes and the AO image from
/// the host's G-buffer, recording into command buffers the host owns and submits. It never
/// submits, waits or creates command buffers on the per-frame path.
///
/// # Frames in flight
/// Per-frame resources live in `frames_in_flight` slots: the frame's slabs (moving objects),
/// the repacked slicemap, the AO image and a timestamp query pool. The host records frame N+1
/// into another slot while frame N executes. All slots are used on one queue: barriers order
/// accesses across frames in submission order.
///
/// # The frame lifecycle: how the module learns what the GPU did
/// The module never waits; the host tells it two things.
/// - [`AoModule::begin_frame`]`(cmd, slot)` opens a frame and says that the slot's previous
///   submission has **completed** (the host waited for its fence, as for its own per-frame
///   resources). That is how the module learns which frames are done: objects it retired (on
///   [`AoModule::resize`] or [`AoModule::set_radius`]) are destroyed once every slot that was
///   in flight or open when they were retired has been begun again.
/// - [`AoModule::frame_submitted`]`(slot)` says that the open frame was **submitted**. Only
///   then does the state the frame leaves behind (the static cache marked built, the tracked
///   layouts and accesses, the latest slicemap) become the module's: a frame recorded and
///   thrown away (swapchain out of date) is simply never marked submitted (or is dropped at
///   once with [`AoModule::discard_frame`]), and the next `begin_frame` starts again from the
///   last submitted frame.
///
/// One frame is open at a time; every `record_*` needs the open frame's slot and command
/// buffer and is an error otherwise.
///
/// # Cascades
/// A scene whose single grid does not fit [`ModuleDesc::cascade`]'s budget gets camera-following
/// levels ([`Cascade`]): every per-level resource (passes, slabs, slicemaps, static
/// slabs) exists once per level, the AO pass blends the levels, and the camera comes from
/// [`AoModule::set_camera_view`] (which [`AoModule::record_frame`] calls with its inputs).
///
/// # Static and dynamic objects
/// Static objects are voxelized once into cached slabs, again only when one of them is added,
/// moved or removed; dynamic objects are voxelized every frame into the slot's slabs. The
/// repack takes the union of both.
///
/// # Recording a frame
/// [`AoModule::record_frame`] records everything after `begin_frame`. A host may instead
/// record any of [`AoModule::record_voxelize`], [`AoModule::record_repack`],
/// [`AoModule::record_ao`] (for instance only the AO, reusing the last frame's voxels, or the
/// AO of two views into two targets). Each is recorded outside any render pass instance.
///
/// Nothing is submitted or waited on while recording, and every pipeline exists from
/// [`AoModule::new`] on (for every vertex position format and normal encoding; through the
/// host's pipeline cache with [`AoModule::with_pipeline_cache`]); descriptors are pushed into
/// the command buffer (VK_KHR_push_descriptor), so nothing is cached by the host's handle
/// values. The one object recording can create is the overlap scratch slab image (and its
/// descriptor sets), the first time objects overlap (counted in the memory check from the
/// start); the merge's pipeline exists from the start like the others.
///
/// # Ownership
/// Everything it creates (images, buffers, pipelines, query pools) is allocated from the
/// [`Context`]'s device and allocator and freed on drop: the host must have waited for every
/// submission that uses the module (each slot's fence, or `vkDeviceWaitIdle`) before dropping
/// it. The module cannot wait itself: it has no fence, and waiting for the device idle would
/// race with the host's other queues.
pub struct AoModule {
    // GPU objects first: they hold the context and are destroyed before it.
    gpu: Gpu,
    /// The host shaders' query sets, one per slot: kept across resize and set_radius.
    queries: QuerySets,
    /// Objects replaced by `resize` or `set_radius`, kept until the frames that may use them
    /// completed.
    retired: Vec<Retired>,
    /// Accesses and caches as recorded so far, the open frame included.
    live: Tracked,
    /// The same as the last submitted frame left them: what `begin_frame` starts from.
    committed: Tracked,
    /// The frame between `begin_frame` and `frame_submitted`.
    open: Option<OpenFrame>,
    /// Per slot: a frame was submitted (or discarded while open: the host may still submit it)
    /// that the host has not yet said completed.
    in_flight: Vec<bool>,
    /// Bumped when a static object is added, moved or removed.
    static_generation: u64,
    /// Where those changes were, for static slabs that need only their columns again.
    static_log: StaticLog,
    /// The static objects' draws (transforms not yet composed with a level's).
    statics: StaticDraws,
    /// Where the camera is (world): the cascade levels centre on it. `None`: the scene's
    /// centre.
    camera: Option<glam::DVec3>,
    /// How far the cascade windows lead the camera, in window sizes, along the view's
    /// direction across the depth axis (zero: centred on the camera).
    camera_ahead: glam::DVec3,
    objects: Objects,
    next_id: u64,
    desc: ModuleDesc,
    /// The host's images counted in the memory check.
    host_bytes: u64,
    /// The host's pipeline cache (null: none), used whenever pipelines are created.
    cache: vk::PipelineCache,
    /// A barrier left out on purpose by a test, to prove that synchronization validation sees
    /// the hazard.
    #[cfg(test)]
    pub(crate) skip_barrier: Option<SkipBarrier>,
    ctx: Arc<Context>,
}

/// The GPU objects that depend on the module's description: rebuilt whole by
/// [`AoModule::set_radius`], their [`Screen`] alone by [`AoModule::resize`].
struct Gpu {
    /// The levels' sizes and placements (one fixed level for a single grid).
    cascade: Cascade,
    levels: Vec<Level>,
    /// What depends on the image size: rebuilt alone by [`AoModule::resize`].
    screen: Screen,
    /// Per slot: the passes' timestamp pairs.
    timestamps: Vec<TimestampPool>,
    /// Level 0's window as of the latest voxelization (the single grid: the grid).
    grid: SliceGrid,
    /// What the frame sees along the levels' depth axis (cascades that follow the view).
    view_range: Option<ViewRangePass>,
    /// What the latest completed frame with a view range saw there.
    seen: Option<Seen>,
}

/// One slicemap level: its passes, per-slot slabs and repacked slicemap, and its static slabs.
struct Level {
    voxelize: VoxelizePass,
    repack: RepackPass,
    slots: Vec<LevelSlot>,
    static_slabs: Image,
}

/// The AO pass's samples: written as a colour attachment, read by the upsample; with the
/// tooling, also copied out for its checks.
const SAMPLE_USAGE: vk::ImageUsageFlags = vk::ImageUsageFlags::from_raw(
    vk::ImageUsageFlags::COLOR_ATTACHMENT.as_raw()
        | vk::ImageUsageFlags::SAMPLED.as_raw()
        | if cfg!(feature = "tooling") {
            vk::ImageUsageFlags::TRANSFER_SRC.as_raw()
        } else {
            0
        },
);

/// The GPU objects that depend on the image size.
struct Screen {
    ao: AoPass,
    /// When the AO pass writes samples ([`AoPassDesc::writes_samples`]): the pass from the
    /// slots' sample images to the output.
    upsample: Option<UpsamplePass>,
    /// Per slot.
    images: Vec<SlotImages>,
}

/// One slot's AO image, the AO pass's samples when it writes them (the upsample's input), and
/// the bent normals when the module writes them.
struct SlotImages {
    ao: Image,
    samples: Option<Image>,
    bent: Option<Image>,
}

/// What outlives a frame and must follow only submitted frames.
#[derive(Debug, Clone, PartialEq)]
struct Tracked {
    levels: Vec<LevelTracked>,
    /// The slot whose slicemaps were repacked last: what the AO pass reads.
    latest_slicemap: Option<usize>,
    slots: Vec<ScreenAccess>,
    /// Per slot: a view range was recorded into its buffer, to be read once its frame
    /// completed.
    view_range: Vec<bool>,
}

/// One level's cache state and the last access to its images.
#[derive(Debug, Clone, PartialEq)]
struct LevelTracked {
    static_access: Access,
    /// The static generation and the placement the static slabs hold (`None`: not built).
    static_built: Option<(u64, Placement)>,
    static_count: usize,
    /// Per slot: the last access to its slabs and to its slicemap, whether its slabs hold
    /// dynamic objects, and the placement its slicemap was repacked at.
    slabs: Vec<Access>,
    slicemap: Vec<Access>,
    dynamic: Vec<bool>,
    placement: Vec<Option<Placement>>,
    /// Per slot, for a cascade level: the static generation and placement its slicemap holds
    /// the static slabs of, with no dynamic object (`None`: anything else), so that a scroll
    /// repacks only the uncovered band.
    repacked: Vec<Option<(u64, Placement)>>,
}

/// The last access to each of one slot's screen images.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ScreenAccess {
    ao: Access,
    samples: Access,
    bent: Access,
}

impl Tracked {
    /// Nothing built, nothing accessed.
    fn new(slots: usize, levels: usize) -> Self {
        let level = LevelTracked {
            static_access: Access::Nothing,
            static_built: None,
            static_count: 0,
            slabs: vec![Access::Nothing; slots],
            slicemap: vec![Access::Nothing; slots],
            dynamic: vec![false; slots],
            placement: vec![None; slots],
            repacked: vec![None; slots],
        };
        let nothing = ScreenAccess {
            ao: Access::Nothing,
            samples: Access::Nothing,
            bent: Access::Nothing,
        };
        Self {
            levels: vec![level; levels],
            latest_slicemap: None,
            slots: vec![nothing; slots],
            view_range: vec![false; slots],
        }
    }
}

/// The frame being recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct OpenFrame {
    slot: usize,
    cmd: vk::CommandBuffer,
    /// Bit `Pass as u32`: the pass's timestamps were written this frame (a query is written
    /// once between resets, so a pass recorded again, as for a second view, is not re-timed).
    timed: u32,
    /// The slot whose slicemaps the query set was written for this frame, if it was.
    queried: Option<usize>,
}

/// GPU objects no longer used by new frames, waiting for the slots that may still use them.
struct Retired {
    /// Per slot: still to be begun again (its last frame may read the objects).
    pending: Vec<bool>,
    _objects: Box<dyn Send + Sync>,
}

/// A barrier that a test may leave out on purpose, to prove that synchronization validation
/// sees the hazard.
#[cfg(test)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum SkipBarrier {
    RepackToAo,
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
        Self::build(ctx, desc, 0, vk::PipelineCache::null())
    }

    /// Like [`Self::new`], creating every pipeline (now and on [`Self::resize`] or
    /// [`Self::set_radius`]) through the host's pipeline cache.
    ///
    /// # Errors
    /// As [`Self::new`].
    ///
    /// # Safety
    /// `cache` is a pipeline cache of the context's device (or null) that stays alive while
    /// the module does, and that no other thread uses during this call, [`Self::resize`] or
    /// [`Self::set_radius`] (Vulkan's external synchronisation of the cache).
    pub unsafe fn with_pipeline_cache(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        Self::build(ctx, desc, 0, cache)
    }

    /// Like [`Self::new`], counting `host_bytes` more of the host's own images (its G-buffer)
    /// in the check that everything fits the device's memory (the standalone host's).
    #[cfg(feature = "tooling")]
    pub(crate) fn with_host_memory(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        host_bytes: u64,
    ) -> Result<Self> {
        Self::build(ctx, desc, host_bytes, vk::PipelineCache::null())
    }

    fn build(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        host_bytes: u64,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let gpu = Gpu::new(ctx, desc, host_bytes, cache)?;
        let slots = desc.frames_in_flight;
        let queries = QuerySets::new(ctx, slots)?;
        let levels = gpu.levels.len();
        Ok(Self {
            gpu,
            queries,
            retired: Vec::new(),
            live: Tracked::new(slots, levels),
            committed: Tracked::new(slots, levels),
            open: None,
            in_flight: vec![false; slots],
            static_generation: 0,
            static_log: StaticLog::default(),
            statics: StaticDraws::default(),
            camera: None,
            camera_ahead: glam::DVec3::ZERO,
            objects: Objects::default(),
            next_id: 0,
            desc: *desc,
            host_bytes,
            cache,
            #[cfg(test)]
            skip_barrier: None,
            ctx: ctx.clone(),
        })
    }

    /// Changes the image size (of the host's depth and normal images and the AO output),
    /// keeping the objects, the grid, the static cache and every pipeline: only the slots' AO
    /// images (and the AO pass's per-size buffers) are rebuilt. The old ones are destroyed once the frames that may
    /// use them have completed (see "The frame lifecycle" above). An open frame is discarded: its
    /// state is not committed (its command buffer, if the host still submits it, stays valid).
    ///
    /// # Errors
    /// As [`Self::new`] for the new size; the module is unchanged on error.
    pub fn resize(&mut self, width: u32, height: u32) -> Result<()> {
        let desc = ModuleDesc {
            width,
            height,
            ..self.desc
        };
        let scale = check_desc(&self.ctx, &desc)?;
        check_memory(&self.ctx, &self.gpu.cascade, &desc, self.host_bytes)?;
        let screen = Screen::new(
            &self.ctx,
            &desc,
            scale,
            &self.gpu.cascade,
            self.cache,
            Some(&self.gpu.screen),
        )?;
        let old = std::mem::replace(&mut self.gpu.screen, screen);
        self.retire(Box::new(old));
        self.desc = desc;
        // The new images have seen nothing; everything else is as the last submitted frame
        // left it.
        self.live = self.committed.clone();
        for t in [&mut self.live, &mut self.committed] {
            for a in &mut t.slots {
                a.ao = Access::Nothing;
                a.samples = Access::Nothing;
                a.bent = Access::Nothing;
            }
        }
        Ok(())
    }

    /// Changes the tangent-sphere radius R and the voxels per R, rebuilding the grid (over the
    /// same bounds) and keeping the objects; otherwise as [`Self::resize`].
    ///
    /// # Errors
    /// As [`Self::new`] for the new grid; the module is unchanged on error.
    pub fn set_radius(&mut self, radius: f64, voxels_per_radius: f64) -> Result<()> {
        let desc = ModuleDesc {
            radius,
            voxels_per_radius,
            ..self.desc
        };
        self.rebuild(&desc)
    }

    fn rebuild(&mut self, desc: &ModuleDesc) -> Result<()> {
        let gpu = Gpu::new(&self.ctx, desc, self.host_bytes, self.cache)?;
        let old = std::mem::replace(&mut self.gpu, gpu);
        self.retire(Box::new(old));
        self.desc = *desc;
        self.live = Tracked::new(desc.frames_in_flight, self.gpu.levels.len());
        self.committed = self.live.clone();
        Ok(())
    }

    /// Keeps `objects` until every slot in flight or open now has been begun again (then no
    /// frame can use them); destroys them now when there is none. Discards the open frame,
    /// whose slot then counts as in flight until it is begun again: the host may still submit
    /// its command buffer, which uses objects later calls retire too.
    fn retire(&mut self, objects: Box<dyn Send + Sync>) {
        if let Some(open) = self.open.take() {
            self.in_flight[open.slot] = true;
        }
        self.retire_after_frames(objects);
    }

    /// Keeps `objects` until every slot in flight, and the open frame's, was begun again; the
    /// open frame stays open.
    fn retire_after_frames(&mut self, objects: Box<dyn Send + Sync>) {
        let mut pending = self.in_flight.clone();
        if let Some(open) = self.open {
            pending[open.slot] = true;
        }
        if pending.iter().any(|p| *p) {
            self.retired.push(Retired {
                pending,
                _objects: objects,
            });
        }
    }

    /// Whether the static slabs hold the static objects as they are now (as of the last
    /// submitted frame, or the open one), at every level: a diagnostic for hosts and tests.
    pub fn static_cache_current(&self) -> bool {
        self.live.levels.iter().all(|l| {
            l.static_built
                .is_some_and(|(g, _)| g == self.static_generation)
        })
    }

    /// Makes the next [`Self::record_voxelize`] voxelize every static object again, at every
    /// level, from scratch: after a host changed a static mesh's buffer contents in place, or
    /// to measure a full voxelization.
    pub fn invalidate_static_cache(&mut self) {
        self.static_generation += 1;
        // Anything may have changed anywhere: every level rebuilds all its static columns.
        self.static_log.forget(self.static_generation);
    }

    /// Sets where the camera is (world), for the cascade levels to centre on from the next
    /// [`Self::record_voxelize`] on; [`Self::record_frame`] sets it from its inputs' view
    /// matrix. A single grid ignores it.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a position that is not finite.
    pub fn set_camera_position(&mut self, position: glam::DVec3) -> Result<()> {
        if !position.is_finite() {
            return Err(Error::InvalidArgument(format!(
                "camera position must be finite, got {position}"
            )));
        }
        self.camera = Some(position);
        self.camera_ahead = glam::DVec3::ZERO;
        Ok(())
    }

    /// Sets the camera from its view and projection matrices (as [`AoInputs`](crate::AoInputs)
    /// has them), for the cascade levels to follow from the next [`Self::record_voxelize`] on;
    /// [`Self::record_frame`] calls it with its inputs. The windows are centred on the eye,
    /// then moved ahead along the view's direction across the depth axis by the share of
    /// their size that makes the frustum leave a window through its front and its sides at
    /// the same distance (0.5 / tan(half the horizontal field of view) - 0.5, at most 0.4: a
    /// 60 degree view leads by 0.37), so that what the camera sees stays in finer levels
    /// longer. Turning the camera then moves the windows: a quarter turn at 60 degrees
    /// voxelizes about half of each window again. Orthographic views, and views along the
    /// depth axis (looking straight down), are centred. Once a frame has seen its surfaces
    /// ([`CascadeDesc::follow_view`](crate::CascadeDesc::follow_view)), each window sits,
    /// across the depth axis and along it, where it holds the most of what the view saw (an
    /// aerial view sees nothing below and behind the eye). A single grid ignores it.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a view that is not invertible.
    pub fn set_camera_view(&mut self, view: &glam::DMat4, projection: &glam::DMat4) -> Result<()> {
        let world_from_view = view.inverse();
        let eye = world_from_view.transform_point3(glam::DVec3::ZERO);
        let forward = world_from_view.transform_vector3(glam::DVec3::NEG_Z);
        if !(eye.is_finite() && forward.is_finite()) {
            return Err(Error::InvalidArgument(
                "the view matrix is not invertible".into(),
            ));
        }
        let mut across = forward;
        across[self.gpu.cascade.level_shape(0).depth_axis] = 0.0;
        // A perspective projection has w = -z (row 3 = (0, 0, -1, 0)); its x scale is
        // 1 / tan(half the horizontal field of view).
        let perspective = projection.w_axis.w == 0.0;
        let lead = if perspective && across.length() > 0.25 * forward.length() {
            (0.5 * projection.x_axis.x.abs() - 0.5).clamp(0.0, 0.4)
        } else {
            0.0
        };
        self.camera = Some(eye);
        self.camera_ahead = across.normalize_or_zero() * lead;
        Ok(())
    }

    /// How many replaced GPU object sets are still waiting for their frames to complete.
    pub fn retired_count(&self) -> usize {
        self.retired.len()
    }
}

impl Gpu {
    fn new(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        host_bytes: u64,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let scale = check_desc(ctx, desc)?;
        let max_raster = max_raster(ctx);
        let cascade = Cascade::plan(
            &desc.bounds,
            desc.radius,
            desc.voxels_per_radius,
            &desc.lattice_planes,
            &desc.cascade,
            desc.frames_in_flight,
            desc.layout,
            GridLimits { max_raster },
        )?;
        check_memory(ctx, &cascade, desc, host_bytes)?;
        let mut levels = Vec::new();
        for level in 0..cascade.levels() {
            let grid = cascade.level_shape(level);
            let name = |what: &str| {
                if cascade.levels() == 1 {
                    format!("slicemap {what}")
                } else {
                    format!("slicemap level {level} {what}")
                }
            };
            let mut slots = Vec::new();
            for slot in 0..desc.frames_in_flight {
                slots.push(LevelSlot {
                    slabs: VoxelizePass::create_slabs(
                        ctx,
                        &grid,
                        &name(&format!("slabs slot {slot}")),
                    )?,
                    slicemap: RepackPass::create_output(
                        ctx,
                        &grid,
                        desc.layout,
                        &name(&format!("slot {slot}")),
                    )?,
                });
            }
            let static_slabs = VoxelizePass::create_slabs(ctx, &grid, &name("static slabs"))?;
            let pairs: Vec<(&Image, &Buffer)> =
                slots.iter().map(|s| (&s.slabs, &s.slicemap)).collect();
            let repack = RepackPass::new(ctx, &grid, desc.layout, &static_slabs, &pairs, cache)?;
            let voxelize =
                VoxelizePass::new(ctx, &grid, desc.estimator.thin_solid_width(level), cache)?;
            levels.push(Level {
                voxelize,
                repack,
                slots,
                static_slabs,
            });
        }
        let mut timestamps = Vec::new();
        for slot in 0..desc.frames_in_flight {
            timestamps.push(TimestampPool::new(
                ctx,
                &format!("slicemap-ao timestamps slot {slot}"),
                Pass::COUNT as u32,
            )?);
        }
        let screen = Screen::new(ctx, desc, scale, &cascade, cache, None)?;
        let grid = cascade.window(0, cascade.place(0, desc.bounds.centre(), None, None));
        let view_range = (cascade.scrolls() && desc.cascade.follow_view)
            .then(|| ViewRangePass::new(ctx, cascade.levels(), desc.frames_in_flight, cache))
            .transpose()?;
        Ok(Self {
            cascade,
            levels,
            screen,
            timestamps,
            grid,
            view_range,
            seen: None,
        })
    }
}

impl Screen {
    /// The AO pass (and the upsample when it writes samples) and every slot's images for
    /// `desc`'s size, over `cascade`'s levels; the passes sharing `previous`'s pipelines when
    /// given (the same module at another size).
    fn new(
        ctx: &Arc<Context>,
        desc: &ModuleDesc,
        scale: u32,
        cascade: &Cascade,
        cache: vk::PipelineCache,
        previous: Option<&Screen>,
    ) -> Result<Self> {
        let extent = vk::Extent2D {
            width: desc.width,
            height: desc.height,
        };
        let ao_desc = AoPassDesc {
            extent,
            format: desc.output_format,
            slots: desc.frames_in_flight,
            voxels_per_radius: desc.voxels_per_radius as f32,
            layout: desc.layout,
            scale,
            count_loads: desc.count_loads,
            bent_normal_format: desc.bent_normal_format,
            depth_axis: cascade.level_shape(0).depth_axis,
            albedo: desc.albedo,
            estimator: desc.estimator,
            cascade_levels: if cascade.scrolls() {
                cascade.levels()
            } else {
                0
            },
        };
        // Checked before any image is made (the pass checks again).
        AoPass::check_options(&ao_desc)?;
        let (samples_w, samples_h) = AoPass::output_size(&ao_desc);
        let samples = ao_desc.writes_samples();
        let mut output_usage = vk::ImageUsageFlags::COLOR_ATTACHMENT
            | vk::ImageUsageFlags::TRANSFER_SRC
            | vk::ImageUsageFlags::SAMPLED;
        if samples {
            // The upsample writes it from a compute pass.
            output_usage |= vk::ImageUsageFlags::STORAGE;
        }
        let mut images = Vec::new();
        for slot in 0..desc.frames_in_flight {
            images.push(SlotImages {
                ao: Image::new(
                    ctx,
                    &ImageDesc::single(
                        &format!("ambient occlusion slot {slot}"),
                        desc.output_format,
                        extent,
                        output_usage,
                    ),
                )?,
                samples: if samples {
                    Some(Image::new(
                        ctx,
                        &ImageDesc::single(
                            &format!("ambient occlusion samples slot {slot}"),
                            SAMPLE_FORMAT,
                            vk::Extent2D {
                                width: samples_w,
                                height: samples_h,
                            },
                            SAMPLE_USAGE,
                        ),
                    )?)
                } else {
                    None
                },
                bent: match desc.bent_normal_format {
                    Some(format) => Some(Image::new(
                        ctx,
                        &ImageDesc::single(
                            &format!("bent normals slot {slot}"),
                            format,
                            extent,
                            vk::ImageUsageFlags::COLOR_ATTACHMENT
                                | vk::ImageUsageFlags::TRANSFER_SRC
                                | vk::ImageUsageFlags::SAMPLED,
                        ),
                    )?),
                    None => None,
                },
            });
        }
        if let Some(previous) = previous {
            // Another size of the same passes: their pipelines are shared, not rebuilt.
            return Ok(Self {
                ao: previous.ao.resized(extent)?,
                upsample: previous.upsample.as_ref().map(|u| u.resized(extent)),
                images,
            });
        }
        let ao = AoPass::new(ctx, &ao_desc, cache)?;
        let upsample = if samples {
            Some(UpsamplePass::new(
                ctx,
                extent,
                desc.output_format,
                scale,
                ao_desc.direction_phases() > 1,
                ao_desc.voxels_per_radius,
                desc.frames_in_flight,
                desc.albedo,
                cache,
            )?)
        } else {
            None
        };
        Ok(Self {
            ao,
            upsample,
            images,
        })
    }
}

/// The largest image side the device can render.
fn max_raster(ctx: &Context) -> u32 {
    let limits = ctx.limits();
    limits
        .max_image_dimension2_d
        .min(limits.max_framebuffer_width)
        .min(limits.max_framebuffer_height)
}

/// Checks what the description asks of the device; returns the AO pass's scale (1 or 2).
fn check_desc(ctx: &Context, desc: &ModuleDesc) -> Result<u32> {
    let max_raster = max_raster(ctx);
    if desc.width == 0 || desc.height == 0 || desc.width > max_raster || desc.height > max_raster {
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
    let scale = desc.ao_scale.divisor();
    if desc.count_loads && !ctx.enabled_features().fragment_stores_and_atomics {
        return Err(Error::Unsupported(
            "counting loads needs fragmentStoresAndAtomics enabled on the device".into(),
        ));
    }
    // Checked before any image is made (the pass itself checks again).
    if scale == 2 && desc.layout.brick().is_none() {
        return Err(Error::InvalidArgument(format!(
            "AO scale 0.5 needs a brick layout, not {}",
            desc.layout.name()
        )));
    }
    Ok(scale)
}

impl AoModule {
    /// The voxel grid fitted to [`ModuleDesc::bounds`].
    pub fn grid(&self) -> &SliceGrid {
        &self.gpu.grid
    }

    /// The description the module was built with.
    pub fn desc(&self) -> &ModuleDesc {
        &self.desc
    }

    /// Bytes of GPU memory the slicemap takes: every level's slab images (per slot, static,
    /// the overlap scratch when objects overlap) and repacked slicemaps.
    pub fn slicemap_bytes(&self) -> u64 {
        let g = &self.gpu;
        g.levels
            .iter()
            .enumerate()
            .map(|(l, level)| {
                let grid = g.cascade.level_shape(l as u32);
                let sets = level.slots.len() as u64 + 1 + level.voxelize.has_scratch() as u64;
                grid.slab_bytes() * sets + self.desc.layout.bytes(&grid) * level.slots.len() as u64
            })
            .sum()
    }

    /// The levels' sizes and placement rules (one fixed level for a single grid).
    pub fn cascade(&self) -> &Cascade {
        &self.gpu.cascade
    }

    /// Each level's window as of the latest voxelization (before any: centred on the scene):
    /// one entry, the grid, for a single grid.
    pub fn level_grids(&self) -> Vec<SliceGrid> {
        let c = &self.gpu.cascade;
        (0..c.levels())
            .map(|l| {
                let placed = self
                    .live
                    .latest_slicemap
                    .and_then(|slot| self.live.levels[l as usize].placement[slot]);
                let p = placed.unwrap_or_else(|| c.place(l, self.desc.bounds.centre(), None, None));
                c.window(l, p)
            })
            .collect()
    }

    /// Per level, the world range along the depth axis (up, for a city) of what the latest
    /// completed frame saw within the level's columns, from which the level's slices are
    /// placed (`None`: nothing seen yet, or a single grid, or
    /// [`CascadeDesc::follow_view`](crate::CascadeDesc::follow_view) off). Beside
    /// [`Self::level_grids`], it shows where each level sits against what the view sees.
    pub fn seen_depth_ranges(&self) -> Vec<Option<(f64, f64)>> {
        let c = &self.gpu.cascade;
        (0..c.levels())
            .map(|l| {
                let seen = self.gpu.seen.as_ref()?;
                c.seen_world_range(l, &seen[l as usize].bins)
            })
            .collect()
    }

    /// The context the module records with.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    fn check_slot(&self, slot: usize) -> Result<()> {
        if slot < self.gpu.timestamps.len() {
            Ok(())
        } else {
            Err(Error::InvalidArgument(format!(
                "frame slot {slot} out of range (frames in flight: {})",
                self.gpu.timestamps.len()
            )))
        }
    }
}

/// Fails early, with a clear message, when the grid's images would not fit the device.
fn check_memory(
    ctx: &Context,
    cascade: &Cascade,
    desc: &ModuleDesc,
    host_bytes: u64,
) -> Result<()> {
    let slots = desc.frames_in_flight as u64;
    let pixels = desc.width as u64 * desc.height as u64;
    // The AO pass's samples (SAMPLE_FORMAT, 16 bytes), at half resolution or for the cosine
    // estimator.
    let samples = if desc.ao_scale == AoScale::Half {
        pixels / 4 * 16
    } else if desc.estimator != Estimator::Sphere {
        pixels * 16
    } else {
        0
    };
    let counter = if desc.count_loads { pixels * 16 } else { 0 };
    let bent = if desc.bent_normal_format.is_some() {
        pixels * 16 * slots
    } else {
        0
    };
    let grid = cascade.level_shape(0);
    let slicemap: u64 = (0..cascade.levels())
        .map(|l| level_bytes(&cascade.level_shape(l), desc.frames_in_flight, desc.layout))
        .sum();
    let need = slicemap + (pixels * 2 + samples) * slots + counter + bent + host_bytes;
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
            "the grid ({}x{}x{} voxels{}) and images need {} MiB, more than 80% of the device's {} MiB heap; use a larger radius or a smaller image",
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            if cascade.levels() > 1 {
                format!(", {} levels", cascade.levels())
            } else {
                String::new()
            },
            need >> 20,
            heap >> 20
        )));
    }
    Ok(())
}
