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

use crate::error::{Error, Result};
use crate::grid::{GridLimits, SliceGrid};
use crate::passes::ao::{AoPass, AoPassDesc, HALF_FORMAT};
use crate::passes::repack::RepackPass;
use crate::passes::upsample::UpsamplePass;
use crate::passes::voxelize::VoxelizePass;
use crate::vk::barrier::Access;
use crate::vk::resources::{Buffer, Image, ImageDesc};
use crate::vk::timestamps::TimestampPool;
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

mod desc;
mod frame;
mod objects;
mod timings;

pub use desc::{ModuleDesc, Motion, ObjectDesc, ObjectId};
pub use timings::{Pass, PassTimings};

use frame::FrameSlot;
use objects::Object;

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
    /// At half resolution: the pass from the slots' half images to the output.
    upsample: Option<UpsamplePass>,
    slots: Vec<FrameSlot>,
    static_slabs: Image,
    static_access: Access,
    static_dirty: bool,
    static_count: usize,
    /// The slot whose slicemap was repacked last: what the AO pass reads.
    latest_slicemap: Option<usize>,
    objects: Vec<(ObjectId, Object)>,
    next_id: u64,
    grid: SliceGrid,
    desc: ModuleDesc,
    /// A barrier left out on purpose by a test, to prove that synchronization validation sees
    /// the hazard.
    #[cfg(test)]
    pub(crate) skip_barrier: Option<SkipBarrier>,
    ctx: Arc<Context>,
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
        let scale = match desc.ao_scale {
            1.0 => 1,
            0.5 => 2,
            other => {
                return Err(Error::InvalidArgument(format!(
                    "AO scale must be 1 or 0.5, got {other}"
                )))
            }
        };
        let ao_desc = AoPassDesc {
            extent: vk::Extent2D {
                width: desc.width,
                height: desc.height,
            },
            format: desc.output_format,
            slots: desc.frames_in_flight,
            voxels_per_radius: desc.voxels_per_radius as f32,
            layout: desc.layout,
            scale,
            count_loads: desc.count_loads,
            bent_normal_format: desc.bent_normal_format,
            // Set once the grid is fitted.
            depth_axis: 0,
            albedo: desc.albedo,
        };
        // Checked before any image is made (the pass checks again).
        AoPass::check_options(&ao_desc)?;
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
        let ao_desc = AoPassDesc {
            depth_axis: grid.depth_axis,
            ..ao_desc
        };
        if desc.count_loads {
            let f = unsafe {
                ctx.instance
                    .get_physical_device_features(ctx.physical_device)
            };
            if f.fragment_stores_and_atomics != vk::TRUE {
                return Err(Error::Unsupported(
                    "counting loads needs fragmentStoresAndAtomics".into(),
                ));
            }
        }
        // Checked before any image is made (the pass itself checks again).
        if scale == 2 && desc.layout.brick().is_none() {
            return Err(Error::InvalidArgument(format!(
                "AO scale 0.5 needs a brick layout, not {}",
                desc.layout.name()
            )));
        }
        let (half_w, half_h) = AoPass::output_size(&ao_desc);
        let mut slots = Vec::new();
        for slot in 0..desc.frames_in_flight {
            slots.push(FrameSlot {
                slabs: VoxelizePass::create_slabs(
                    ctx,
                    &grid,
                    &format!("slicemap slabs slot {slot}"),
                )?,
                slabs_access: Access::Nothing,
                slicemap: RepackPass::create_output(
                    ctx,
                    &grid,
                    desc.layout,
                    &format!("slicemap slot {slot}"),
                )?,
                slicemap_access: Access::Nothing,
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
                half: if scale == 2 {
                    Some(Image::new(
                        ctx,
                        &ImageDesc {
                            name: &format!("half-resolution ambient occlusion slot {slot}"),
                            format: HALF_FORMAT,
                            extent: vk::Extent2D {
                                width: half_w,
                                height: half_h,
                            },
                            layers: 1,
                            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT
                                | vk::ImageUsageFlags::SAMPLED,
                            array: false,
                            layer_views: false,
                        },
                    )?)
                } else {
                    None
                },
                half_access: Access::Nothing,
                bent: match desc.bent_normal_format {
                    Some(format) => Some(Image::new(
                        ctx,
                        &ImageDesc {
                            name: &format!("bent normals slot {slot}"),
                            format,
                            extent,
                            layers: 1,
                            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT
                                | vk::ImageUsageFlags::TRANSFER_SRC
                                | vk::ImageUsageFlags::SAMPLED,
                            array: false,
                            layer_views: false,
                        },
                    )?),
                    None => None,
                },
                bent_access: Access::Nothing,
                timestamps: TimestampPool::new(
                    ctx,
                    &format!("slicemap-ao timestamps slot {slot}"),
                    Pass::COUNT as u32,
                )?,
            });
        }
        let static_slabs = VoxelizePass::create_slabs(ctx, &grid, "slicemap static slabs")?;
        let pairs: Vec<(&Image, &Buffer)> = slots.iter().map(|s| (&s.slabs, &s.slicemap)).collect();
        let repack = RepackPass::new(ctx, &grid, desc.layout, &static_slabs, &pairs)?;
        let ao = AoPass::new(ctx, &ao_desc)?;
        let upsample = if scale == 2 {
            Some(UpsamplePass::new(
                ctx,
                extent,
                desc.output_format,
                desc.frames_in_flight,
                desc.albedo,
            )?)
        } else {
            None
        };
        let voxelize = VoxelizePass::new(ctx, &grid)?;
        Ok(Self {
            voxelize,
            repack,
            ao,
            upsample,
            slots,
            static_slabs,
            static_access: Access::Nothing,
            static_dirty: false,
            static_count: 0,
            latest_slicemap: None,
            objects: Vec::new(),
            next_id: 0,
            grid,
            desc: *desc,
            #[cfg(test)]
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

    /// Bytes of GPU memory the slicemap takes: every slab image (per slot, static, the overlap
    /// scratch when objects overlap) and every repacked image.
    pub fn slicemap_bytes(&self) -> u64 {
        let slabs = self.grid.slab_bytes();
        let sets = self.slots.len() as u64 + 1 + self.voxelize.has_scratch() as u64;
        slabs * sets + self.desc.layout.bytes(&self.grid) * self.slots.len() as u64
    }

    /// The context the module records with.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    fn slot(&self, slot: usize) -> Result<&FrameSlot> {
        self.slots.get(slot).ok_or_else(|| {
            Error::InvalidArgument(format!(
                "frame slot {slot} out of range (frames in flight: {})",
                self.slots.len()
            ))
        })
    }
}

/// Fails early, with a clear message, when the grid's images would not fit the device.
fn check_memory(ctx: &Context, grid: &SliceGrid, desc: &ModuleDesc, host_bytes: u64) -> Result<()> {
    let (w, h) = grid.raster();
    let texels = w as u64 * h as u64;
    let slots = desc.frames_in_flight as u64;
    let slab_sets = slots + 2; // per slot, static, overlap scratch
    let pixels = desc.width as u64 * desc.height as u64;
    let half = if desc.ao_scale == 0.5 {
        pixels / 4 * 16
    } else {
        0
    };
    let counter = if desc.count_loads { pixels * 16 } else { 0 };
    let bent = if desc.bent_normal_format.is_some() {
        pixels * 16 * slots
    } else {
        0
    };
    let need = texels * grid.attachments() as u64 * 16 * slab_sets
        + desc.layout.bytes(grid) * slots
        + (pixels * 2 + half) * slots
        + counter
        + bent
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
