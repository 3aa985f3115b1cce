//! `SlicemapAo`: the three passes wired together for one scene, grid and image size, with the
//! barriers between them and a timestamp pair around each pass.
//!
//! Per frame, in order (each arrow a barrier recorded by `record`):
//! voxelize (slabs) -> repack (slabs -> bytes) -> gbuffer (depth, normal) -> ao (depth, normal,
//! bytes -> ao image).

use crate::ao::AoPass;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gbuffer::GBufferPass;
use crate::geometry::SceneGeometry;
use crate::grid::{GridLimits, SliceGrid};
use crate::repack::RepackPass;
use crate::scene::Scene;
use crate::screen_space::{Method, ScreenSpace, SCREEN_SPACE_RADIUS_IN_R};
use crate::vk::barrier::{self, Access};
use crate::vk::commands::OneShot;
use crate::vk::resources::{Buffer, Image};
use crate::vk::timestamps::TimestampPool;
use crate::vk::Context;
use crate::voxelize::VoxelizePass;
use ash::vk;
use glam::DMat4;
use gpu_allocator::MemoryLocation;
use std::cell::Cell;
use std::sync::Arc;

/// What a renderer is built for.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Tangent-sphere radius R, world units.
    pub radius: f64,
    /// Voxels per R (the paper's choice: 4).
    pub voxels_per_radius: f64,
    pub width: u32,
    pub height: u32,
}

/// The passes, in recording order; the index of each pass's timestamp pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pass {
    Voxelize = 0,
    Repack = 1,
    GBuffer = 2,
    Ao = 3,
}

impl Pass {
    pub const ALL: [Pass; 4] = [Pass::Voxelize, Pass::Repack, Pass::GBuffer, Pass::Ao];

    pub fn name(self) -> &'static str {
        match self {
            Pass::Voxelize => "voxelize",
            Pass::Repack => "repack",
            Pass::GBuffer => "gbuffer",
            Pass::Ao => "ao",
        }
    }
}

/// A barrier that a test may leave out on purpose, to prove that synchronization validation
/// sees the hazard. Not for production use.
#[doc(hidden)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipBarrier {
    RepackToAo,
}

/// GPU milliseconds per pass, from timestamp queries.
#[derive(Debug, Clone, Copy, Default)]
pub struct PassTimings {
    pub millis: [f64; 4],
    /// Raw (begin, end) ticks per pass, for ordering checks.
    pub ticks: [(u64, u64); 4],
}

impl PassTimings {
    pub fn get(&self, pass: Pass) -> f64 {
        self.millis[pass as usize]
    }

    pub fn total(&self) -> f64 {
        self.millis.iter().sum()
    }

    /// Per-pass median over frames (ticks are the last frame's).
    pub fn median<'a>(frames: impl IntoIterator<Item = &'a PassTimings>) -> PassTimings {
        let frames: Vec<&PassTimings> = frames.into_iter().collect();
        let mut out = frames.last().map(|f| **f).unwrap_or_default();
        for (i, m) in out.millis.iter_mut().enumerate() {
            let mut v: Vec<f64> = frames.iter().map(|f| f.millis[i]).collect();
            v.sort_by(f64::total_cmp);
            *m = if v.is_empty() {
                0.0
            } else if v.len() % 2 == 1 {
                v[v.len() / 2]
            } else {
                0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
            };
        }
        out
    }
}

/// The slicemap as read back from the GPU: byte `layer` of column (i, j) holds slices
/// 8 * layer .. 8 * layer + 7.
pub struct SlicemapBits {
    pub width: u32,
    pub height: u32,
    pub layers: u32,
    pub bytes: Vec<u8>,
}

impl SlicemapBits {
    pub fn get(&self, i: u32, j: u32, slice: u32) -> bool {
        let layer = slice / 8;
        let idx = ((layer * self.height + j) * self.width + i) as usize;
        (self.bytes[idx] >> (slice % 8)) & 1 != 0
    }
}

/// Last access of each image, so that the next frame's barriers wait on the right work.
#[derive(Default)]
struct Tracked {
    slabs: Cell<Option<Access>>,
    bytes: Cell<Option<Access>>,
    depth: Cell<Option<Access>>,
    normal: Cell<Option<Access>>,
    ao: Cell<Option<Access>>,
}

fn last(c: &Cell<Option<Access>>) -> Access {
    c.get().unwrap_or(Access::Nothing)
}

pub struct SlicemapAo {
    // Field order is drop order: everything below holds an Arc of the context.
    screen_space: Option<ScreenSpace>,
    ao: AoPass,
    gbuffer: GBufferPass,
    repack: RepackPass,
    voxelize: VoxelizePass,
    geometry: SceneGeometry,
    timestamps: TimestampPool,
    readback: Buffer,
    submit: OneShot,
    tracked: Tracked,
    pub grid: SliceGrid,
    pub settings: Settings,
    pub method: Method,
    scene_bounds: crate::scene::Aabb,
    #[doc(hidden)]
    pub skip_barrier: Option<SkipBarrier>,
    ctx: Arc<Context>,
}

impl SlicemapAo {
    pub fn new(ctx: &Arc<Context>, scene: &Scene, settings: Settings) -> Result<Self> {
        Self::with_method(ctx, scene, settings, Method::Volumetric)
    }

    /// A renderer whose AO stage runs `method` over the same G-buffer. The screen-space methods
    /// skip voxelize and repack (their timestamps then read zero).
    pub fn with_method(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        method: Method,
    ) -> Result<Self> {
        let limits = ctx.limits();
        let max_raster = limits
            .max_image_dimension2_d
            .min(limits.max_framebuffer_width)
            .min(limits.max_framebuffer_height);
        if settings.width == 0
            || settings.height == 0
            || settings.width > max_raster
            || settings.height > max_raster
        {
            return Err(Error::InvalidArgument(format!(
                "image size {}x{} must be between 1x1 and {max_raster}x{max_raster} on this device",
                settings.width, settings.height
            )));
        }
        let grid = SliceGrid::fit(
            &scene.bounds(),
            settings.radius,
            settings.voxels_per_radius,
            GridLimits { max_raster },
        )?;
        let layers = scene.overlap_layers().iter().max().map_or(1, |m| m + 1);
        check_memory(ctx, &grid, layers, &settings)?;

        let geometry = SceneGeometry::new(ctx, scene)?;
        let voxelize = VoxelizePass::new(ctx, &grid, geometry.layers)?;
        let repack = RepackPass::new(ctx, &grid, &voxelize.slabs)?;
        let extent = vk::Extent2D {
            width: settings.width,
            height: settings.height,
        };
        let gbuffer = GBufferPass::new(ctx, extent)?;
        let ao = AoPass::new(ctx, extent, &gbuffer.depth, &gbuffer.normal, &repack.bytes)?;
        let gbuffer_images = (&gbuffer.depth, &gbuffer.normal);
        let screen_space = ScreenSpace::new(ctx, &method, gbuffer_images, ao.ao.format)?;
        let timestamps = TimestampPool::new(ctx, "pass timestamps", Pass::ALL.len() as u32)?;
        let (w, h) = grid.raster();
        let readback_size = (settings.width as u64 * settings.height as u64 * 2)
            .max(w as u64 * h as u64 * grid.byte_layers() as u64);
        let readback = Buffer::new(
            ctx,
            "readback",
            readback_size,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let submit = OneShot::new(ctx, "slicemap-ao frame")?;
        Ok(Self {
            screen_space,
            ao,
            gbuffer,
            repack,
            voxelize,
            geometry,
            timestamps,
            readback,
            submit,
            tracked: Tracked::default(),
            grid,
            settings,
            method,
            scene_bounds: scene.bounds(),
            skip_barrier: None,
            ctx: ctx.clone(),
        })
    }

    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The AO image (R16_UNORM), left as a colour attachment written by the AO pass.
    pub fn ao_image(&self) -> &Image {
        &self.ao.ao
    }

    /// The camera's clip-from-world matrix for this renderer's image and scene, in f64.
    pub fn clip_from_world(&self, camera: &Camera) -> DMat4 {
        let aspect = self.settings.width as f64 / self.settings.height as f64;
        camera.clip_from_world(aspect, &self.scene_bounds)
    }

    /// Records every pass of one frame into `cmd`, with the barriers between them and the
    /// timestamps around each. Submits nothing.
    pub fn record(&self, cmd: vk::CommandBuffer, camera: &Camera) -> Result<()> {
        camera.validate()?;
        let d = &self.ctx.device;
        let t = &self.timestamps;
        let tr = &self.tracked;
        let clip_from_world = self.clip_from_world(camera);
        t.reset(cmd);
        let volumetric = self.method.uses_slicemap();
        if !volumetric {
            // Screen-space methods never read the slicemap: its passes are not recorded, and
            // their timestamp pairs, written back to back, read zero.
            for pass in [Pass::Voxelize, Pass::Repack] {
                t.begin(cmd, pass as u32);
                t.end(cmd, pass as u32);
            }
        }

        if volumetric {
            let _label = self.ctx.label(cmd, "voxelize");
            t.begin(cmd, Pass::Voxelize as u32);
            let slabs = self.voxelize.record(cmd, &self.geometry, last(&tr.slabs));
            t.end(cmd, Pass::Voxelize as u32);
            tr.slabs.set(Some(slabs));
        }

        if volumetric {
            let _label = self.ctx.label(cmd, "repack");
            let (slabs, bytes) = (&self.voxelize.slabs, &self.repack.bytes);
            barrier::record(
                d,
                cmd,
                &[
                    // Voxel writes (raster or merge) complete before repack reads the slabs.
                    barrier::image(
                        slabs.image,
                        slabs.range(),
                        last(&tr.slabs),
                        Access::ComputeStorageRead,
                        false,
                    ),
                    // Repack overwrites the bytes only after the last frame's readers are done.
                    barrier::image(
                        bytes.image,
                        bytes.range(),
                        last(&tr.bytes),
                        Access::ComputeStorageWrite,
                        true,
                    ),
                ],
                &[],
            );
            t.begin(cmd, Pass::Repack as u32);
            self.repack.record(cmd);
            t.end(cmd, Pass::Repack as u32);
            tr.slabs.set(Some(Access::ComputeStorageRead));
            tr.bytes.set(Some(Access::ComputeStorageWrite));
        }

        {
            let _label = self.ctx.label(cmd, "gbuffer");
            let (depth, normal) = (&self.gbuffer.depth, &self.gbuffer.normal);
            barrier::record(
                d,
                cmd,
                &[
                    // Depth and normals are rewritten after last frame's AO pass has read them.
                    barrier::image(
                        depth.image,
                        depth.range(),
                        last(&tr.depth),
                        Access::DepthAttachmentWrite,
                        true,
                    ),
                    barrier::image(
                        normal.image,
                        normal.range(),
                        last(&tr.normal),
                        Access::ColorAttachmentWrite,
                        true,
                    ),
                ],
                &[],
            );
            t.begin(cmd, Pass::GBuffer as u32);
            self.gbuffer
                .record(cmd, &self.geometry, clip_from_world, camera.eye);
            t.end(cmd, Pass::GBuffer as u32);
        }

        {
            let _label = self.ctx.label(cmd, "ao");
            let (depth, normal, bytes, ao) = (
                &self.gbuffer.depth,
                &self.gbuffer.normal,
                &self.repack.bytes,
                &self.ao.ao,
            );
            let mut images = vec![
                // The G-buffer's depth and normal writes complete before AO samples them.
                barrier::image(
                    depth.image,
                    depth.range(),
                    Access::DepthAttachmentWrite,
                    Access::FragmentSampledRead,
                    false,
                ),
                barrier::image(
                    normal.image,
                    normal.range(),
                    Access::ColorAttachmentWrite,
                    Access::FragmentSampledRead,
                    false,
                ),
                // The AO image is overwritten after its last reader (last frame's readback).
                barrier::image(
                    ao.image,
                    ao.range(),
                    last(&tr.ao),
                    Access::ColorAttachmentWrite,
                    true,
                ),
            ];
            if volumetric && self.skip_barrier != Some(SkipBarrier::RepackToAo) {
                // Repack's byte writes complete before AO fetches them (same layout, GENERAL).
                images.push(barrier::image(
                    bytes.image,
                    bytes.range(),
                    Access::ComputeStorageWrite,
                    Access::FragmentSampledReadGeneral,
                    false,
                ));
            }
            barrier::record(d, cmd, &images, &[]);
            t.begin(cmd, Pass::Ao as u32);
            match &self.screen_space {
                None => self.ao.record(
                    cmd,
                    &self.grid,
                    clip_from_world.inverse(),
                    self.settings.voxels_per_radius as f32,
                ),
                Some(screen_space) => screen_space.pass().record(
                    cmd,
                    ao,
                    camera,
                    camera.near_plane(&self.scene_bounds),
                    SCREEN_SPACE_RADIUS_IN_R * self.settings.radius,
                ),
            }
            t.end(cmd, Pass::Ao as u32);
            tr.depth.set(Some(Access::FragmentSampledRead));
            tr.normal.set(Some(Access::FragmentSampledRead));
            if volumetric {
                tr.bytes.set(Some(Access::FragmentSampledReadGeneral));
            }
            tr.ao.set(Some(Access::ColorAttachmentWrite));
        }
        Ok(())
    }

    /// Timings of the last frame whose queries are complete; `None` while the GPU is still on
    /// it. Never waits.
    pub fn timings(&self) -> Result<Option<PassTimings>> {
        let Some(ticks) = self.timestamps.ticks()? else {
            return Ok(None);
        };
        let Some(ms) = self.timestamps.millis()? else {
            return Ok(None);
        };
        let mut t = PassTimings::default();
        t.millis.copy_from_slice(&ms);
        t.ticks.copy_from_slice(&ticks);
        Ok(Some(t))
    }

    /// Renders one frame, waits, and returns AO per pixel (row 0 at the top, 1 = unoccluded)
    /// with the frame's pass timings.
    pub fn render(&self, camera: &Camera) -> Result<(Vec<f32>, PassTimings)> {
        let ao = &self.ao.ao;
        self.submit.run(|cmd| {
            self.record(cmd, camera)?;
            self.copy_to_readback(cmd, ao, Access::ColorAttachmentWrite);
            self.tracked.ao.set(Some(Access::TransferRead));
            Ok(())
        })?;
        let data = self.readback.mapped()?;
        let n = (self.settings.width * self.settings.height) as usize;
        let values = data[..n * 2]
            .chunks_exact(2)
            .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32 / 65535.0)
            .collect();
        let timings = self.timings()?.ok_or(Error::Vulkan {
            call: "vkGetQueryPoolResults",
            result: vk::Result::NOT_READY,
        })?;
        Ok((values, timings))
    }

    /// Voxelizes and repacks only, waits, and reads the R8 slicemap back (tests compare it with
    /// the CPU voxelizer).
    pub fn voxelize_and_read(&self) -> Result<SlicemapBits> {
        let bytes = &self.repack.bytes;
        let tr = &self.tracked;
        self.submit.run(|cmd| {
            let d = &self.ctx.device;
            let slabs = self.voxelize.record(cmd, &self.geometry, last(&tr.slabs));
            barrier::record(
                d,
                cmd,
                &[
                    // As in `record`: voxel writes before repack reads, old readers before overwrite.
                    barrier::image(
                        self.voxelize.slabs.image,
                        self.voxelize.slabs.range(),
                        slabs,
                        Access::ComputeStorageRead,
                        false,
                    ),
                    barrier::image(
                        bytes.image,
                        bytes.range(),
                        last(&tr.bytes),
                        Access::ComputeStorageWrite,
                        true,
                    ),
                ],
                &[],
            );
            self.repack.record(cmd);
            self.copy_to_readback(cmd, bytes, Access::ComputeStorageWrite);
            tr.slabs.set(Some(Access::ComputeStorageRead));
            tr.bytes.set(Some(Access::TransferRead));
            Ok(())
        })?;
        let (w, h) = self.grid.raster();
        let n = (w * h * self.grid.byte_layers()) as usize;
        Ok(SlicemapBits {
            width: w,
            height: h,
            layers: self.grid.byte_layers(),
            bytes: self.readback.mapped()?[..n].to_vec(),
        })
    }

    /// Copies every layer of `image` (whose last access was `prev`) into the readback buffer,
    /// tightly packed, layer after layer.
    fn copy_to_readback(&self, cmd: vk::CommandBuffer, image: &Image, prev: Access) {
        let d = &self.ctx.device;
        // The image's last writes complete before the copy reads it.
        barrier::record(
            d,
            cmd,
            &[barrier::image(
                image.image,
                image.range(),
                prev,
                Access::TransferRead,
                false,
            )],
            &[],
        );
        let region = vk::BufferImageCopy::default()
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: image.aspect,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: image.layers,
            })
            .image_extent(vk::Extent3D {
                width: image.extent.width,
                height: image.extent.height,
                depth: 1,
            });
        unsafe {
            d.cmd_copy_image_to_buffer(
                cmd,
                image.image,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                self.readback.buffer,
                &[region],
            )
        };
        // The copy's writes are visible to the host once the fence signals.
        barrier::record(
            d,
            cmd,
            &[],
            &[barrier::buffer(
                self.readback.buffer,
                Access::TransferWrite,
                Access::HostRead,
            )],
        );
    }
}

/// Fails early, with a clear message, when the grid's images would not fit the device.
fn check_memory(ctx: &Context, grid: &SliceGrid, layers: u32, s: &Settings) -> Result<()> {
    let (w, h) = grid.raster();
    let texels = w as u64 * h as u64;
    let slab_copies = if layers > 1 { 2 } else { 1 };
    let need = texels * grid.attachments() as u64 * 16 * slab_copies
        + texels * grid.byte_layers() as u64
        + s.width as u64 * s.height as u64 * (4 + 8 + 2 + 2);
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
            "the grid ({}x{}x{} voxels) and images need {} MiB, more than 80% of the device's {} MiB heap; use a larger --radius or smaller --size",
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            need >> 20,
            heap >> 20
        )));
    }
    Ok(())
}
