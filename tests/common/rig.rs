//! A minimal engine host for the lifecycle and hostile-input tests: the module, the standalone
//! host's G-buffer and scene buffers, one submit-and-wait command buffer.

use ash::vk;
use glam::DMat4;
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::gpu::{image_barrier, Access, Buffer, Image, ImageDesc, OneShot};
use slicemap_ao::tooling::host::gbuffer::GBufferPass;
use slicemap_ao::tooling::host::geometry::SceneGeometry;
use slicemap_ao::tooling::{Camera, Scene};
use slicemap_ao::{AoInputs, AoModule, Context, ModuleDesc, Motion};
use std::sync::Arc;

/// The module's description for `scene` at `width` x `height`, R16 output.
pub fn module_desc(scene: &Scene, width: u32, height: u32, slots: usize) -> ModuleDesc {
    ModuleDesc {
        output_format: vk::Format::R16_UNORM,
        frames_in_flight: slots,
        // The analytic checks of the suite are the sphere's.
        estimator: slicemap_ao::Estimator::Sphere,
        ..ModuleDesc::new(scene.bounds(), scene.defaults.radius, width, height)
    }
}

/// Field order is drop order: the submitter (whose drop waits for the device) first.
pub struct Rig {
    pub submit: OneShot,
    pub module: AoModule,
    pub gbuffer: GBufferPass,
    pub readback: Buffer,
    pub geometry: SceneGeometry,
    pub transforms: Vec<DMat4>,
    pub camera: Camera,
    pub ctx: Arc<Context>,
}

impl Rig {
    /// Every object static (so that the static cache is exercised).
    pub fn new(ctx: &Arc<Context>, scene: &Scene, desc: &ModuleDesc) -> Self {
        let mut module = AoModule::new(ctx, desc).unwrap();
        let geometry = SceneGeometry::new(ctx, scene).unwrap();
        for i in 0..geometry.objects.len() {
            let d = geometry.object_desc(i, Motion::Static, module.grid());
            // SAFETY: the geometry's buffers outlive the module (field order).
            unsafe { module.add_object(d).unwrap() };
        }
        let transforms = geometry.rest_transforms();
        Self {
            submit: OneShot::new(ctx, "rig").unwrap(),
            gbuffer: Self::gbuffer(ctx, desc),
            readback: Self::readback(ctx, desc),
            module,
            geometry,
            transforms,
            camera: scene.defaults.camera(),
            ctx: ctx.clone(),
        }
    }

    pub fn gbuffer(ctx: &Arc<Context>, desc: &ModuleDesc) -> GBufferPass {
        let extent = vk::Extent2D {
            width: desc.width,
            height: desc.height,
        };
        GBufferPass::new(ctx, extent).unwrap()
    }

    pub fn readback(ctx: &Arc<Context>, desc: &ModuleDesc) -> Buffer {
        let size = desc.width as u64 * desc.height as u64 * 2;
        let usage = vk::BufferUsageFlags::TRANSFER_DST;
        Buffer::new(ctx, "rig readback", size, usage, MemoryLocation::GpuToCpu).unwrap()
    }

    /// A host-owned AO target of the module's format and size.
    pub fn target(&self) -> Image {
        let d = self.module.desc();
        Image::new(
            &self.ctx,
            &ImageDesc {
                name: "host AO target",
                format: d.output_format,
                extent: vk::Extent2D {
                    width: d.width,
                    height: d.height,
                },
                layers: 1,
                usage: vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
                array: false,
                layer_views: false,
            },
        )
        .unwrap()
    }

    pub fn projection(&self) -> DMat4 {
        let d = self.module.desc();
        self.camera
            .projection(d.width as f64 / d.height as f64, 0.05)
    }

    /// Records the G-buffer of `camera` into `gbuffer` (this rig's scene and transforms).
    ///
    /// # Safety
    /// `cmd` is the rig's device's, recording, outside a render pass; `gbuffer` lives until
    /// the submission completes.
    pub unsafe fn inputs(
        &self,
        cmd: vk::CommandBuffer,
        gbuffer: &mut GBufferPass,
        camera: &Camera,
    ) -> AoInputs {
        let projection = self.projection();
        let (geometry, transforms) = (&self.geometry, &self.transforms);
        unsafe { gbuffer.record_for_ao(cmd, geometry, transforms, camera.view(), projection) }
    }

    /// Records the G-buffer of the rig's own camera into its own G-buffer pass.
    ///
    /// # Safety
    /// `cmd` is the rig's device's, recording, outside a render pass.
    pub unsafe fn own_inputs(&mut self, cmd: vk::CommandBuffer) -> AoInputs {
        let projection = self.projection();
        let view = self.camera.view();
        let (geometry, transforms) = (&self.geometry, &self.transforms);
        unsafe {
            self.gbuffer
                .record_for_ao(cmd, geometry, transforms, view, projection)
        }
    }

    /// One whole frame in `slot` (submitted and waited for): the AO per pixel.
    pub fn frame(&mut self, slot: usize) -> Vec<f32> {
        let cmd = self.submit.begin().unwrap();
        // SAFETY: `cmd` was just begun.
        let inputs = unsafe { self.own_inputs(cmd) };
        // SAFETY: `cmd` was just begun, the slot's last frame was waited for; the G-buffer and
        // readback live in `self`.
        unsafe {
            self.module.begin_frame(cmd, slot).unwrap();
            self.module.record_frame(cmd, slot, &inputs).unwrap();
            self.module
                .record_ao_readback(cmd, slot, self.readback.handle(), 0, self.readback.size())
                .unwrap();
        }
        self.submit.submit_and_wait().unwrap();
        self.module.frame_submitted(slot).unwrap();
        unorm16(&self.readback)
    }
}

/// R16_UNORM texels of `buffer` as floats.
pub fn unorm16(buffer: &Buffer) -> Vec<f32> {
    buffer
        .mapped()
        .unwrap()
        .chunks_exact(2)
        .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32 / 65535.0)
        .collect()
}

/// Records one pipeline barrier of `images`.
///
/// # Safety
/// `cmd` is `device`'s, recording, outside a render pass.
pub unsafe fn record_image_barriers(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    images: &[vk::ImageMemoryBarrier2],
) {
    let dependency = vk::DependencyInfo::default().image_memory_barriers(images);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dependency) };
}

/// Records the barrier that makes a fresh host target writable as a colour attachment.
///
/// # Safety
/// As [`record_image_barriers`]; `target` lives until the submission completes.
pub unsafe fn target_writable(ctx: &Context, cmd: vk::CommandBuffer, target: &Image) {
    // Nothing earlier: the target's old contents are discarded.
    let barrier = image_barrier(
        target.handle(),
        target.range(),
        Access::Nothing,
        Access::ColorAttachmentWrite,
        true,
    );
    unsafe { record_image_barriers(&ctx.device, cmd, &[barrier]) };
}

/// The largest absolute difference between two images.
pub fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}
