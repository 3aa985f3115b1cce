//! `SlicemapAo`: a standalone host of [`AoModule`] for one scene, camera and image size: it
//! owns the scene's vertex buffer, a G-buffer pass and a one-shot submission. The CLI and the
//! tests use it; engines use [`AoModule`] directly.
//!
//! Per frame, in order: voxelize, repack (the module), G-buffer (this host), AO (the module).

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::grid::{LatticePlanes, SliceGrid};
use crate::module::{AoModule, ModuleDesc, Motion, ObjectId, Pass, PassTimings};
use crate::passes::ao::LoadCount;
use crate::passes::ao::AO_FORMATS;
use crate::passes::repack::SlicemapBits;
use crate::tooling::baselines::{Method, ScreenSpace, SCREEN_SPACE_RADIUS_IN_R};
use crate::tooling::camera::Camera;
use crate::tooling::host::gbuffer::{GBufferLayout, GBufferPass};
use crate::tooling::host::geometry::SceneGeometry;
use crate::tooling::query::{QueryPoint, QueryProbe, QueryValue};
use crate::tooling::scene::Scene;
use crate::vk::barrier::{self, Access};
use crate::vk::commands::OneShot;
use crate::vk::resources::{Buffer, Image, ImageDesc};
use crate::vk::timestamps::TimestampPool;
use crate::vk::Context;
use crate::{AoScale, AoTarget, CascadeDesc, Estimator, SlicemapLayout};
use ash::vk;
use glam::{DMat4, DVec3};
use gpu_allocator::MemoryLocation;
use std::sync::Arc;
use std::time::{Duration, Instant};

pub mod gbuffer;
pub mod geometry;
#[cfg(test)]
mod tests;

#[cfg(test)]
use crate::module::SkipBarrier;

/// Frames rendered and thrown away before timing: lavapipe compiles each pipeline on first use.
pub const WARM_UP_FRAMES: u32 = 2;

/// What a renderer is built for.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Tangent-sphere radius R, world units.
    pub radius: f64,
    /// Voxels per R (the paper's choice: 4).
    pub voxels_per_radius: f64,
    /// Image width in pixels (G-buffer and AO).
    pub width: u32,
    /// Image height in pixels (G-buffer and AO).
    pub height: u32,
}

/// The conventions of the host the standalone renderer plays.
#[derive(Debug, Clone, Copy)]
pub struct HostOptions {
    /// The G-buffer's depth and normal conventions.
    pub gbuffer: GBufferLayout,
    /// R8_UNORM or R16_UNORM.
    pub output_format: vk::Format,
    /// Render into an AO image of the host's instead of the module's own.
    pub host_target: bool,
    /// The module's slicemap layout.
    pub layout: SlicemapLayout,
    /// The module's AO scale.
    pub ao_scale: AoScale,
    /// Make room for [`SlicemapAo::count_loads`].
    pub count_loads: bool,
    /// The module also writes bent normals in this format (RGBA32F, RGBA16F or RG16F), read
    /// back with each frame ([`SlicemapAo::read_bent_normals`]).
    pub bent_normal_format: Option<vk::Format>,
    /// The module's multi-bounce albedo.
    pub albedo: Option<f32>,
    /// The module's slicemap budget and level count.
    pub cascade: CascadeDesc,
    /// The module's estimator.
    pub estimator: Estimator,
    /// Put the finest voxels' faces on the scene's floor: its heaviest plane across the depth
    /// axis ([`LatticePlanes::heaviest`]); false: the grid centred on the scene's box.
    pub lattice_planes: bool,
}

impl Default for HostOptions {
    fn default() -> Self {
        Self {
            gbuffer: GBufferLayout::default(),
            output_format: AO_FORMATS[1],
            host_target: false,
            layout: SlicemapLayout::default(),
            ao_scale: AoScale::Full,
            count_loads: false,
            bent_normal_format: None,
            albedo: None,
            cascade: CascadeDesc::default(),
            estimator: Estimator::Sphere,
            lattice_planes: false,
        }
    }
}

/// Whether the command line and the report put the floor on a voxel face
/// ([`HostOptions::lattice_planes`]) for `estimator` when not told: the sphere estimator gains
/// on every scene with a floor, the cosine estimator not everywhere (docs/accuracy.md).
pub fn floor_on_a_face_by_default(estimator: Estimator) -> bool {
    matches!(estimator, Estimator::Sphere)
}

/// A standalone renderer for one scene: one frame slot, an R16_UNORM (or, with [`HostOptions`],
/// R8_UNORM) AO image, and a submit that waits after every frame. For the CLI, tests and measurements; engines use [`AoModule`].
pub struct SlicemapAo {
    /// First, so that it is dropped first: its drop waits for the device, before any image a
    /// submitted frame used is destroyed.
    submit: OneShot,
    /// The baseline's pass, when `method` is a screen-space one.
    screen_space: Option<ScreenSpace>,
    module: AoModule,
    gbuffer: GBufferPass,
    geometry: SceneGeometry,
    gbuffer_timestamps: TimestampPool,
    readback: Buffer,
    /// The bent normals' readback, when the module writes them.
    bent_readback: Option<Buffer>,
    /// Module id and current world-from-object transform of each scene object.
    objects: Vec<(ObjectId, DMat4)>,
    /// Each scene object's motion.
    motions: Vec<Motion>,
    depth_readback: Option<Buffer>,
    options: HostOptions,
    /// The host's own AO image, when `options.host_target`.
    host_target: Option<Image>,
    target_access: Access,
    /// The next recorded frame uses the instrumented AO shader.
    counting_loads: bool,
    /// The host-shader queries' compute pass, made on first use.
    query_probe: Option<QueryProbe>,
    /// CPU time of the module's calls recording the last frame (camera, begin, voxelize,
    /// repack, AO).
    record_cpu: Duration,
    /// The module's grid (a copy, for reports: changing it changes nothing).
    pub grid: SliceGrid,
    /// The settings the renderer was built with, for reports. Treat as read-only: the images were
    /// created at this size, and [`Self::projection`] and the readbacks read `width` and `height`.
    pub settings: Settings,
    /// The AO estimator the AO stage runs (treat as read-only).
    pub method: Method,
    scene_bounds: Aabb,
    #[cfg(test)]
    pub(crate) skip_barrier: Option<SkipBarrier>,
    ctx: Arc<Context>,
}

impl SlicemapAo {
    /// Every object is voxelized every frame, so that `render` measures the whole per-frame
    /// cost; see [`Self::with_motion`].
    pub fn new(ctx: &Arc<Context>, scene: &Scene, settings: Settings) -> Result<Self> {
        Self::with_motion(ctx, scene, settings, |_| Motion::Dynamic)
    }

    /// Like [`Self::new`], with each object's motion class: static objects are voxelized once
    /// and cached until one of them moves.
    pub fn with_motion(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        motion: impl Fn(usize) -> Motion,
    ) -> Result<Self> {
        Self::with_options(ctx, scene, settings, motion, HostOptions::default())
    }

    /// Like [`Self::with_motion`], playing a host with other conventions (G-buffer layout, AO
    /// format, its own AO target): tests of the module's inputs use it.
    pub fn with_options(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        motion: impl Fn(usize) -> Motion,
        options: HostOptions,
    ) -> Result<Self> {
        Self::build(ctx, scene, settings, motion, options, Method::Volumetric)
    }

    /// A renderer whose AO stage runs `method` over the same G-buffer (the baselines of the
    /// report). The screen-space methods skip voxelize and repack (their timings read zero) and
    /// render into an AO image of the renderer's own.
    pub fn with_method(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        method: Method,
    ) -> Result<Self> {
        Self::with_method_and_options(ctx, scene, settings, method, HostOptions::default())
    }

    /// Like [`Self::with_method`], with the module's layout, AO scale and load counting from
    /// `options` (a screen-space method renders into a host target whatever `options` says).
    pub fn with_method_and_options(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        method: Method,
        options: HostOptions,
    ) -> Result<Self> {
        let options = HostOptions {
            host_target: options.host_target || !method.uses_slicemap(),
            ..options
        };
        Self::build(ctx, scene, settings, |_| Motion::Dynamic, options, method)
    }

    fn build(
        ctx: &Arc<Context>,
        scene: &Scene,
        settings: Settings,
        motion: impl Fn(usize) -> Motion,
        options: HostOptions,
        method: Method,
    ) -> Result<Self> {
        if !method.uses_slicemap() && options.gbuffer != GBufferLayout::default() {
            return Err(Error::InvalidArgument(format!(
                "the {} baseline reads the default G-buffer only (D32 reversed Z, RGBA16F world normals)",
                method.name()
            )));
        }
        let module_desc = ModuleDesc {
            voxels_per_radius: settings.voxels_per_radius,
            output_format: options.output_format,
            frames_in_flight: 1,
            layout: options.layout,
            ao_scale: options.ao_scale,
            count_loads: options.count_loads,
            bent_normal_format: options.bent_normal_format,
            albedo: options.albedo,
            cascade: options.cascade,
            estimator: options.estimator,
            lattice_planes: if options.lattice_planes {
                // The floor: the depth axis's plane (planes across u and v measured worse on
                // `builtin:room`).
                let lattice = SliceGrid::lattice(
                    &scene.bounds(),
                    settings.radius,
                    settings.voxels_per_radius,
                )?;
                scene.lattice_planes().along(lattice.depth_axis)
            } else {
                LatticePlanes::NONE
            },
            ..ModuleDesc::new(
                scene.bounds(),
                settings.radius,
                settings.width,
                settings.height,
            )
        };
        // The G-buffer (depth and normals, at most 16 bytes a pixel), the readbacks and the host
        // target count against the device's memory too.
        let host_bytes = settings.width as u64 * settings.height as u64 * (16 + 4 + 2 + 2);
        let mut module = AoModule::with_host_memory(ctx, &module_desc, host_bytes)?;
        let geometry = SceneGeometry::new(ctx, scene)?;
        let mut objects = Vec::new();
        let mut motions = Vec::new();
        for i in 0..geometry.objects.len() {
            let desc = geometry.object_desc(i, motion(i), module.grid());
            let world_from_object = desc.world_from_object;
            motions.push(desc.motion);
            // SAFETY: the geometry's buffers are of this device, with the usages the scene's
            // meshes need, and live in `self.geometry` as long as the module.
            objects.push((unsafe { module.add_object(desc)? }, world_from_object));
        }
        let extent = vk::Extent2D {
            width: settings.width,
            height: settings.height,
        };
        let gbuffer = GBufferPass::with_layout(ctx, extent, options.gbuffer)?;
        let host_target = if options.host_target {
            let desc = ImageDesc::single(
                "host AO target",
                options.output_format,
                extent,
                // STORAGE: at half resolution the module's upsample (compute) writes it.
                vk::ImageUsageFlags::COLOR_ATTACHMENT
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::STORAGE,
            );
            Some(Image::new(ctx, &desc)?)
        } else {
            None
        };
        let screen_space = match &host_target {
            Some(target) => ScreenSpace::new(
                ctx,
                &method,
                (&gbuffer.depth, &gbuffer.normal),
                target.format(),
            )?,
            None => None,
        };
        // The G-buffer's pair, the screen-space pass's and its denoiser's (when there are).
        let gbuffer_timestamps = TimestampPool::new(ctx, "host timestamps", 3)?;
        let grid = *module.grid();
        let readback_size =
            (settings.width as u64 * settings.height as u64 * 2).max(options.layout.bytes(&grid));
        let readback = Buffer::new(
            ctx,
            "readback",
            readback_size,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let bent_readback = match options.bent_normal_format {
            Some(_) => Some(Buffer::new(
                ctx,
                "bent normal readback",
                settings.width as u64 * settings.height as u64 * 16,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?),
            None => None,
        };
        let submit = OneShot::new(ctx, "slicemap-ao frame")?;
        Ok(Self {
            screen_space,
            module,
            gbuffer,
            geometry,
            gbuffer_timestamps,
            readback,
            bent_readback,
            submit,
            objects,
            motions,
            depth_readback: None,
            options,
            host_target,
            target_access: Access::Nothing,
            counting_loads: false,
            query_probe: None,
            record_cpu: Duration::ZERO,
            grid,
            settings,
            method,
            scene_bounds: scene.bounds(),
            #[cfg(test)]
            skip_barrier: None,
            ctx: ctx.clone(),
        })
    }

    /// The context the renderer records and submits with.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The AO module underneath (one frame slot, slot 0).
    pub fn module(&self) -> &AoModule {
        &self.module
    }

    /// Makes the next frame voxelize every static object at every level from scratch (see
    /// [`AoModule::invalidate_static_cache`]).
    pub fn invalidate_static_cache(&mut self) {
        self.module.invalidate_static_cache();
    }

    /// Moves object `index` of the scene by `offset` from where the scene has it (the G-buffer
    /// and the voxelizer both follow).
    pub fn move_object(&mut self, index: usize, offset: DVec3) -> Result<()> {
        let gpu = self
            .geometry
            .objects
            .get(index)
            .ok_or_else(|| Error::InvalidArgument(format!("no object {index}")))?;
        let m = DMat4::from_translation(gpu.local_origin + offset);
        self.objects[index].1 = m;
        self.module.set_transform(self.objects[index].0, m)
    }

    /// Removes scene object `index` from the module and adds it again where it is (a new id):
    /// what a host does when objects stream out and in.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an index out of range; as [`AoModule::add_object`].
    pub fn readd_object(&mut self, index: usize) -> Result<()> {
        let (id, world_from_object) = *self
            .objects
            .get(index)
            .ok_or_else(|| Error::InvalidArgument(format!("no object {index}")))?;
        self.module.remove_object(id)?;
        let mut desc = self
            .geometry
            .object_desc(index, self.motions[index], self.module.grid());
        desc.world_from_object = world_from_object;
        // SAFETY: as in `build`: the geometry lives in `self` as long as the module.
        self.objects[index].0 = unsafe { self.module.add_object(desc)? };
        Ok(())
    }

    /// The camera's projection (perspective or orthographic, reversed Z or not as the G-buffer
    /// has it) for this renderer's image and scene, in f64.
    pub fn projection(&self, camera: &Camera) -> DMat4 {
        let aspect = self.settings.width as f64 / self.settings.height as f64;
        camera.projection_for(aspect, &self.scene_bounds, self.options.gbuffer.reversed_z)
    }

    /// The camera's clip-from-world matrix for this renderer's image and scene, in f64.
    pub fn clip_from_world(&self, camera: &Camera) -> DMat4 {
        self.projection(camera) * camera.view()
    }

    /// The inverse of [`Self::clip_from_world`], as the product of the two inverses: inverting
    /// the product directly loses the digits of a small scene far from the world origin.
    pub fn world_from_clip(&self, camera: &Camera) -> DMat4 {
        camera.world_from_view() * self.projection(camera).inverse()
    }

    /// Records every pass of one frame into `cmd`, with the barriers between them and the
    /// timestamps around each. Submits nothing.
    pub(crate) fn record(&mut self, cmd: vk::CommandBuffer, camera: &Camera) -> Result<()> {
        camera.validate()?;
        let d = &self.ctx.device;
        let volumetric = self.screen_space.is_none();
        self.gbuffer_timestamps.reset(cmd);
        if volumetric {
            #[cfg(test)]
            {
                self.module.skip_barrier = self.skip_barrier;
            }
            // SAFETY: `cmd` is recording (the caller's), one slot whose previous frame this
            // host waited for; submitted (by `submit_frame`) to the context's queue.
            let projection = self.projection(camera);
            let started = Instant::now();
            self.module.set_camera_view(&camera.view(), &projection)?;
            unsafe {
                self.module.begin_frame(cmd, 0)?;
                self.module.record_voxelize(cmd, 0)?;
                self.module.record_repack(cmd, 0)?;
            }
            self.record_cpu = started.elapsed();
        }

        let inputs = {
            let _label = self.ctx.label(cmd, "gbuffer");
            self.gbuffer_timestamps.begin(cmd, 0);
            let transforms: Vec<DMat4> = self.objects.iter().map(|o| o.1).collect();
            let (view, projection) = (camera.view(), self.projection(camera));
            // SAFETY: `cmd` is the host's one-shot command buffer, recording; the geometry and
            // the G-buffer live in `self` past the frame's wait.
            let inputs = unsafe {
                self.gbuffer
                    .record_for_ao(cmd, &self.geometry, &transforms, view, projection)
            };
            self.gbuffer_timestamps.end(cmd, 0);
            inputs
        };
        if let Some(t) = &self.host_target {
            // The host's target is rewritten after its last reader (a readback).
            let b = barrier::image(
                t.handle(),
                t.range(),
                self.target_access,
                Access::ColorAttachmentWrite,
                true,
            );
            barrier::record(d, cmd, &[b], &[]);
            self.target_access = Access::ColorAttachmentWrite;
        }
        match (&mut self.screen_space, &self.host_target) {
            (Some(screen_space), Some(target)) => {
                let radius = SCREEN_SPACE_RADIUS_IN_R * self.settings.radius;
                let bounds = &self.scene_bounds;
                let (pass, mut denoise) = screen_space.passes();
                {
                    // With a denoiser the main pass draws into the denoiser's input.
                    let main_target = match denoise.as_mut() {
                        Some(d) => d.record_raw_target(cmd),
                        None => target,
                    };
                    let _label = self.ctx.label(cmd, self.method.name());
                    self.gbuffer_timestamps.begin(cmd, 1);
                    pass.record(cmd, main_target, camera, bounds, radius);
                    self.gbuffer_timestamps.end(cmd, 1);
                }
                if let Some(d) = denoise {
                    let _label = self.ctx.label(cmd, Pass::Denoise.name());
                    self.gbuffer_timestamps.begin(cmd, 2);
                    d.record(cmd, target, camera, bounds, radius);
                    self.gbuffer_timestamps.end(cmd, 2);
                }
                Ok(())
            }
            _ => {
                let target = self.host_target.as_ref().map(AoTarget::of);
                // SAFETY: the G-buffer's views and the host target (the module's format and
                // size) live in `self`, in the states `inputs` and the barrier above give.
                let started = Instant::now();
                let recorded = unsafe {
                    if self.counting_loads {
                        self.module
                            .record_ao_counting_loads(cmd, 0, &inputs, target.as_ref())
                    } else {
                        self.module.record_ao(cmd, 0, &inputs, target.as_ref())
                    }
                };
                self.record_cpu += started.elapsed();
                recorded
            }
        }
    }

    /// CPU milliseconds the module's recording calls took for the last frame (setting the
    /// camera, begin, voxelize, repack and AO; not this host's G-buffer or submission).
    pub fn record_cpu_ms(&self) -> f64 {
        self.record_cpu.as_secs_f64() * 1e3
    }

    /// Timings of the last frame, once it has completed: the module's passes and this host's
    /// G-buffer. With a screen-space method, voxelize and repack were not recorded (`None`), the
    /// baseline's pass is timed as [`Pass::Ao`] and GTAO's denoiser, when on, as
    /// [`Pass::Denoise`] (`None` otherwise).
    pub fn timings(&self) -> Result<PassTimings> {
        let g = self.gbuffer_timestamps.ticks()?;
        let missing = || Error::Vulkan {
            call: "vkGetQueryPoolResults",
            result: vk::Result::NOT_READY,
        };
        let mut t = if self.screen_space.is_some() {
            let mut t = PassTimings::default();
            let at = g[1].ok_or_else(missing)?;
            t.ticks[Pass::Ao as usize] = Some(at);
            t.millis[Pass::Ao as usize] = Some(self.gbuffer_timestamps.millis(at));
            if let Some(dt) = g[2] {
                t.ticks[Pass::Denoise as usize] = Some(dt);
                t.millis[Pass::Denoise as usize] = Some(self.gbuffer_timestamps.millis(dt));
            }
            t
        } else {
            let t = self.module.timings(0)?;
            for pass in [Pass::Voxelize, Pass::Repack, Pass::Ao] {
                t.get(pass).ok_or_else(missing)?;
            }
            t
        };
        let gt = g[0].ok_or_else(missing)?;
        t.ticks[Pass::GBuffer as usize] = Some(gt);
        t.millis[Pass::GBuffer as usize] = Some(self.gbuffer_timestamps.millis(gt));
        Ok(t)
    }

    /// Renders [`WARM_UP_FRAMES`] frames, then `frames` timed ones; returns the last frame's AO
    /// and the per-pass medians.
    pub fn measure(&mut self, camera: &Camera, frames: u32) -> Result<(Vec<f32>, PassTimings)> {
        for _ in 0..WARM_UP_FRAMES {
            self.render(camera)?;
        }
        let mut ao = Vec::new();
        let mut timings = Vec::new();
        for _ in 0..frames.max(1) {
            let (values, t) = self.render(camera)?;
            ao = values;
            timings.push(t);
        }
        Ok((ao, PassTimings::median(&timings)))
    }

    /// Renders one frame, waits, and returns AO per pixel (row 0 at the top, 1 = unoccluded)
    /// with the frame's pass timings.
    pub fn render(&mut self, camera: &Camera) -> Result<(Vec<f32>, PassTimings)> {
        let cmd = self.submit.begin()?;
        self.record(cmd, camera)?;
        self.record_ao_readback(cmd)?;
        self.submit_frame()?;
        Ok((self.read_ao()?, self.timings()?))
    }

    /// Like [`Self::render`], and also returns the frame's depth per pixel (0 where no
    /// geometry is seen, with reversed Z), to tell which pixels' surfaces moved between frames.
    /// Needs a D32_SFLOAT G-buffer.
    pub fn render_with_depth(
        &mut self,
        camera: &Camera,
    ) -> Result<(Vec<f32>, Vec<f32>, PassTimings)> {
        self.render_reading_gbuffer(camera, None)
    }

    /// [`Self::render_with_depth`], also copying the normal image into `normals` when given.
    fn render_reading_gbuffer(
        &mut self,
        camera: &Camera,
        normals: Option<&Buffer>,
    ) -> Result<(Vec<f32>, Vec<f32>, PassTimings)> {
        if self.gbuffer.layout.depth_format != vk::Format::D32_SFLOAT {
            return Err(Error::InvalidArgument(
                "depth readback needs a D32_SFLOAT G-buffer".into(),
            ));
        }
        let depth_buffer = match self.depth_readback.take() {
            Some(b) => b,
            None => {
                let size = self.settings.width as u64 * self.settings.height as u64 * 4;
                let usage = vk::BufferUsageFlags::TRANSFER_DST;
                Buffer::new(
                    &self.ctx,
                    "depth readback",
                    size,
                    usage,
                    MemoryLocation::GpuToCpu,
                )?
            }
        };
        let cmd = self.submit.begin()?;
        self.record(cmd, camera)?;
        self.record_ao_readback(cmd)?;
        // SAFETY: `cmd` is the one-shot's, recording; the buffers hold the images and outlive
        // the frame's wait.
        unsafe {
            self.gbuffer.record_depth_readback(cmd, &depth_buffer);
            if let Some(normals) = normals {
                self.gbuffer.record_normal_readback(cmd, normals);
            }
        }
        self.submit_frame()?;
        let depth = depth_buffer
            .mapped()?
            .chunks_exact(4)
            .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        self.depth_readback = Some(depth_buffer);
        let (ao, timings) = (self.read_ao()?, self.timings()?);
        Ok((ao, depth, timings))
    }

    /// Renders one frame like [`Self::render`] and returns, with its AO, every pixel's
    /// G-buffer surface (row 0 at the top): the world point its depth unprojects to and its
    /// world normal, `None` where no geometry is seen. Needs the default G-buffer layout (D32
    /// depth, reversed Z, RGBA16F world normals).
    ///
    /// # Errors
    /// As [`Self::render`]; [`Error::InvalidArgument`] for another G-buffer layout.
    pub fn render_surfaces(&mut self, camera: &Camera) -> Result<(Vec<f32>, Vec<Surface>)> {
        let l = self.gbuffer.layout;
        if l != GBufferLayout::default() {
            return Err(Error::InvalidArgument(
                "surface readback needs the default G-buffer layout".into(),
            ));
        }
        let (w, h) = (self.settings.width as usize, self.settings.height as usize);
        let normals = Buffer::new(
            &self.ctx,
            "normal readback",
            (w * h * 8) as u64,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let (ao, depth, _) = self.render_reading_gbuffer(camera, Some(&normals))?;
        let world_from_clip = self.world_from_clip(camera);
        let normal = normals.mapped()?;
        let half = |i: usize| f16_to_f32(u16::from_ne_bytes([normal[i], normal[i + 1]])) as f64;
        let surfaces = (0..w * h)
            .map(|i| {
                let z = depth[i] as f64;
                if z == 0.0 {
                    return None;
                }
                let (x, y) = (i % w, i / w);
                let ndc = DVec3::new(
                    (x as f64 + 0.5) / w as f64 * 2.0 - 1.0,
                    (y as f64 + 0.5) / h as f64 * 2.0 - 1.0,
                    z,
                );
                let n = DVec3::new(half(8 * i), half(8 * i + 2), half(8 * i + 4));
                Some((world_from_clip.project_point3(ndc), n))
            })
            .collect();
        Ok((ao, surfaces))
    }

    /// Renders one frame like [`Self::render`] and returns the AO pass's samples, before the
    /// upsample's resolve and the multi-bounce fit (row 0 at the top; the pass's output size):
    /// per sample its AO and tangent plane. Only where the module writes samples (half
    /// resolution, the cosine estimator).
    ///
    /// # Errors
    /// As [`Self::render`]; [`Error::InvalidArgument`] where the module writes no samples.
    pub fn render_samples(&mut self, camera: &Camera) -> Result<Vec<[f32; 4]>> {
        let (w, h) = self.module.ao_sample_size();
        let buffer = Buffer::new(
            &self.ctx,
            "samples readback",
            w as u64 * h as u64 * 16,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let cmd = self.submit.begin()?;
        self.record(cmd, camera)?;
        // SAFETY: inside the frame `record` opened in `cmd`; the buffer outlives the wait.
        unsafe {
            self.module
                .record_samples_readback(cmd, 0, buffer.handle(), 0, buffer.size())?
        };
        self.submit_frame()?;
        let data = &buffer.mapped()?[..(w * h * 16) as usize];
        let f = |c: &[u8]| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]);
        Ok(data
            .chunks_exact(16)
            .map(|c| [f(&c[0..4]), f(&c[4..8]), f(&c[8..12]), f(&c[12..16])])
            .collect())
    }

    /// Renders one frame like [`Self::render`], then runs the host-shader queries at `points`
    /// in the same frame (after the AO pass, through [`AoModule::query_bindings`]), and
    /// returns the AO per pixel and the queries' values.
    ///
    /// # Errors
    /// As [`Self::render`] and [`QueryProbe::record`]; [`Error::InvalidArgument`] with a
    /// screen-space method.
    pub fn render_and_query(
        &mut self,
        camera: &Camera,
        points: &[QueryPoint],
    ) -> Result<(Vec<f32>, Vec<QueryValue>)> {
        if self.screen_space.is_some() {
            return Err(Error::InvalidArgument(
                "queries read the slicemap: the volumetric method only".into(),
            ));
        }
        if self.query_probe.is_none() {
            self.query_probe = Some(QueryProbe::new(&self.ctx, &self.module)?);
        }
        let cmd = self.submit.begin()?;
        self.record(cmd, camera)?;
        // SAFETY: inside the frame `record` opened in `cmd`; the probe's buffers outlive the
        // frame's wait below.
        unsafe {
            let bindings = self.module.query_bindings(cmd, 0)?;
            if let Some(probe) = &mut self.query_probe {
                probe.record(cmd, &bindings, points)?;
            }
        }
        self.record_ao_readback(cmd)?;
        self.submit_frame()?;
        let values = match &self.query_probe {
            Some(probe) => probe.read(points.len())?,
            None => Vec::new(),
        };
        Ok((self.read_ao()?, values))
    }

    /// Submits the recorded frame and waits; tells the module its frame was submitted.
    fn submit_frame(&mut self) -> Result<()> {
        self.submit.submit_and_wait()?;
        match self.module.open_slot() {
            Some(slot) => self.module.frame_submitted(slot),
            None => Ok(()),
        }
    }

    fn record_ao_readback(&mut self, cmd: vk::CommandBuffer) -> Result<()> {
        if let (Some(buffer), false) = (&self.bent_readback, self.counting_loads) {
            // SAFETY: inside the frame `record` opened in `cmd`.
            unsafe {
                let (b, size) = (buffer.handle(), buffer.size());
                self.module
                    .record_bent_normal_readback(cmd, 0, b, 0, size)?
            };
        }
        match &self.host_target {
            Some(t) => {
                // SAFETY: the readback holds the target and outlives the frame's wait.
                self.target_access = unsafe {
                    t.record_copy_to_buffer(cmd, self.target_access, self.readback.handle(), 0)
                };
                Ok(())
            }
            // SAFETY: inside the frame `record` opened in `cmd`.
            None => unsafe {
                let (b, size) = (self.readback.handle(), self.readback.size());
                self.module.record_ao_readback(cmd, 0, b, 0, size)
            },
        }
    }

    fn read_ao(&self) -> Result<Vec<f32>> {
        let data = self.readback.mapped()?;
        let n = (self.settings.width * self.settings.height) as usize;
        Ok(if self.options.output_format == vk::Format::R8_UNORM {
            data[..n].iter().map(|b| *b as f32 / 255.0).collect()
        } else {
            data[..n * 2]
                .chunks_exact(2)
                .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32 / 65535.0)
                .collect()
        })
    }

    /// The last rendered frame's bent normals (world space, row 0 at the top; (0, 0, 0) where
    /// no geometry is seen, except with the octahedral format, which cannot say so), decoded
    /// from the module's format.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without [`HostOptions::bent_normal_format`].
    pub fn read_bent_normals(&self) -> Result<Vec<[f32; 3]>> {
        let (Some(buffer), Some(format)) = (&self.bent_readback, self.options.bent_normal_format)
        else {
            return Err(Error::InvalidArgument(
                "the renderer was built without bent normals".into(),
            ));
        };
        let n = (self.settings.width * self.settings.height) as usize;
        let cascaded = self.module.cascade().scrolls();
        let data = buffer.mapped()?;
        let f32_at =
            |i: usize| f32::from_ne_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]);
        let f16_at = |i: usize| f16_to_f32(u16::from_ne_bytes([data[i], data[i + 1]]));
        Ok((0..n)
            .map(|i| match format {
                vk::Format::R32G32B32A32_SFLOAT => {
                    [f32_at(16 * i), f32_at(16 * i + 4), f32_at(16 * i + 8)]
                }
                vk::Format::R16G16B16A16_SFLOAT => {
                    [f16_at(8 * i), f16_at(8 * i + 2), f16_at(8 * i + 4)]
                }
                _ => octahedral_decode(f16_at(4 * i), f16_at(4 * i + 2)),
            })
            // Cascade levels blend their unit vectors across a band: renormalized here.
            .map(|b| {
                let v = glam::Vec3::from(b);
                if cascaded && v.length_squared() > 0.0 {
                    v.normalize().to_array()
                } else {
                    b
                }
            })
            .collect())
    }

    /// Voxelizes and repacks only, waits, and reads the repacked slicemap back (tests compare
    /// it with the CPU voxelizer).
    pub fn voxelize_and_read(&mut self) -> Result<SlicemapBits> {
        let cmd = self.submit.begin()?;
        // SAFETY: `cmd` was just begun; the previous frame was waited for.
        unsafe {
            self.module.begin_frame(cmd, 0)?;
            self.module.record_voxelize(cmd, 0)?;
            self.module.record_repack(cmd, 0)?;
            let (b, size) = (self.readback.handle(), self.readback.size());
            self.module.record_slicemap_readback(cmd, b, 0, size)?;
        }
        self.submit_frame()?;
        let layout = self.options.layout;
        let n = layout.bytes(&self.grid) as usize;
        Ok(SlicemapBits {
            layout,
            columns: self.grid.raster(),
            extent: layout.extent(&self.grid),
            bytes: self.readback.mapped()?[..n].to_vec(),
        })
    }

    /// Renders one frame with the instrumented AO shader (the module must have been built with
    /// [`HostOptions::count_loads`]) and returns its load count and per-pixel records (see
    /// [`AoModule::load_records`]).
    pub fn count_loads(&mut self, camera: &Camera) -> Result<(LoadCount, Vec<[f32; 4]>)> {
        if self.screen_space.is_some() {
            return Err(Error::InvalidArgument(
                "loads are counted for the volumetric method only".into(),
            ));
        }
        let cmd = self.submit.begin()?;
        self.counting_loads = true;
        let recorded = self.record(cmd, camera);
        self.counting_loads = false;
        recorded?;
        self.submit_frame()?;
        Ok((self.module.load_count()?, self.module.load_records()?))
    }
}

/// A pixel's G-buffer surface: world point and world normal (not normalized); `None` where
/// no geometry is seen.
pub type Surface = Option<(DVec3, DVec3)>;

/// The unit vector of a signed octahedral encoding (Cigolle et al. 2014), as the shaders decode
/// it.
pub fn octahedral_decode(x: f32, y: f32) -> [f32; 3] {
    let mut n = glam::Vec3::new(x, y, 1.0 - x.abs() - y.abs());
    let f = (-n.z).max(0.0);
    n.x += if n.x >= 0.0 { -f } else { f };
    n.y += if n.y >= 0.0 { -f } else { f };
    n.normalize_or_zero().to_array()
}

/// An IEEE half-precision value's f32.
fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let (e, m) = ((h >> 10) & 0x1f, (h & 0x3ff) as f32);
    sign * match e {
        0 => m * 2f32.powi(-24),
        31 if m == 0.0 => f32::INFINITY,
        31 => f32::NAN,
        _ => (1.0 + m / 1024.0) * 2f32.powi(e as i32 - 15),
    }
}
