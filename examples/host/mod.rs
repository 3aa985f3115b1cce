//! A minimal host engine that embeds slicemap-ao: its own instance, device, gpu-allocator,
//! per-frame command buffers and fences, and its own G-buffer (reversed-Z depth, world
//! normals), with two frames in flight. Shared by `examples/embed.rs` and `tests/embed.rs`.
#![allow(dead_code)]

use ash::vk;
use glam::{DMat4, DVec3};
use gpu_allocator::vulkan::Allocator;
use gpu_allocator::MemoryLocation;
use slicemap_ao::tooling::gpu::messenger_create_info;
use slicemap_ao::tooling::gpu::Buffer;
use slicemap_ao::tooling::host::gbuffer::GBufferPass;
use slicemap_ao::tooling::host::geometry::SceneGeometry;
use slicemap_ao::tooling::scene::Scene;
use slicemap_ao::AoScale;
use slicemap_ao::ValidationLog;
use slicemap_ao::{create_allocator, create_device, Context, EnabledFeatures, HostDevice};
use slicemap_ao::{AoModule, ModuleDesc, Motion, ObjectId, Pass, PassTimings};
use slicemap_ao::{Error, Result};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

pub struct HostConfig {
    pub validate: bool,
    pub frames: u32,
    pub frames_in_flight: usize,
    pub width: u32,
    pub height: u32,
    /// Write every n-th frame's AO to `dir` as PNG.
    pub png: Option<(u32, PathBuf)>,
}

pub struct HostReport {
    /// Timings of every completed frame, read a frame later without waiting.
    pub timings: Vec<PassTimings>,
    pub pngs: Vec<PathBuf>,
    /// Mean AO of each frame written to PNG (to see that the image changes).
    pub png_means: Vec<f64>,
    pub validation: Option<Arc<ValidationLog>>,
}

/// The host's own Vulkan objects, destroyed by the host after everything of the module.
struct HostVulkan {
    entry: ash::Entry,
    instance: ash::Instance,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    queue: vk::Queue,
    queue_family: u32,
    /// What `create_device` enabled, for `HostDevice::enabled`.
    enabled: EnabledFeatures,
    allocator: Option<Arc<Mutex<Allocator>>>,
}

impl Drop for HostVulkan {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.device_wait_idle();
            // The allocator frees its blocks through the device: it goes first.
            drop(self.allocator.take());
            self.device.destroy_device(None);
            if let Some((d, m)) = self.messenger.take() {
                d.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

fn vk_err(call: &'static str) -> impl Fn(vk::Result) -> Error {
    move |result| Error::Vulkan { call, result }
}

fn create_host_vulkan(validate: bool, log: Option<&Arc<ValidationLog>>) -> Result<HostVulkan> {
    let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
    let app = vk::ApplicationInfo::default()
        .application_name(c"embed host")
        .api_version(vk::API_VERSION_1_3);
    let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
    let extensions = [
        ash::ext::debug_utils::NAME.as_ptr(),
        ash::ext::validation_features::NAME.as_ptr(),
    ];
    let enables = [
        vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION,
        vk::ValidationFeatureEnableEXT::BEST_PRACTICES,
    ];
    let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
    let log_ptr = log.map_or(std::ptr::null(), Arc::as_ptr);
    let mut messenger_info = messenger_create_info(log_ptr);
    let mut info = vk::InstanceCreateInfo::default().application_info(&app);
    if validate {
        info = info
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions)
            .push_next(&mut features)
            .push_next(&mut messenger_info);
    }
    let instance =
        unsafe { entry.create_instance(&info, None) }.map_err(vk_err("vkCreateInstance"))?;
    let messenger = if validate {
        let d = ash::ext::debug_utils::Instance::new(&entry, &instance);
        let m = unsafe { d.create_debug_utils_messenger(&messenger_create_info(log_ptr), None) }
            .map_err(vk_err("vkCreateDebugUtilsMessengerEXT"))?;
        Some((d, m))
    } else {
        None
    };
    let physical_device = unsafe { instance.enumerate_physical_devices() }
        .map_err(vk_err("vkEnumeratePhysicalDevices"))?
        .into_iter()
        .next()
        .ok_or_else(|| Error::Unsupported("no Vulkan device".into()))?;
    let queue_family =
        unsafe { instance.get_physical_device_queue_family_properties(physical_device) }
            .iter()
            .position(|f| {
                f.queue_flags
                    .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
            })
            .ok_or_else(|| Error::Unsupported("no graphics queue".into()))? as u32;
    // A real engine checks the features slicemap-ao needs (slicemap_ao::REQUIRED_FEATURES)
    // are supported, enables them with its own, and remembers what it enabled.
    let (device, enabled) = create_device(&instance, physical_device, queue_family)?;
    let queue = unsafe { device.get_device_queue(queue_family, 0) };
    let allocator = create_allocator(&instance, &device, physical_device)?;
    Ok(HostVulkan {
        entry,
        instance,
        messenger,
        physical_device,
        device,
        queue,
        queue_family,
        enabled,
        allocator: Some(Arc::new(Mutex::new(allocator))),
    })
}

/// One frame slot of the host: its command buffer, fence and G-buffer.
struct HostFrame {
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    gbuffer: GBufferPass,
    readback: Buffer,
    /// The frame number whose AO this slot's readback holds, once its fence signals.
    pending_png: Option<u32>,
    submitted: bool,
}

/// Runs the host: the built-in default scene with the sphere and the torus moving, the rest
/// static, for `config.frames` frames.
pub fn run(config: &HostConfig) -> Result<HostReport> {
    let log = config.validate.then(|| Arc::new(ValidationLog::default()));
    let host = create_host_vulkan(config.validate, log.as_ref())?;
    let report = run_frames(&host, config, log.clone());
    // Everything of the module is gone by now; the host's objects go last (in Drop).
    drop(host);
    report.map(|mut r| {
        r.validation = log;
        r
    })
}

fn run_frames(
    host: &HostVulkan,
    config: &HostConfig,
    _log: Option<Arc<ValidationLog>>,
) -> Result<HostReport> {
    // SAFETY: the host's objects belong together, are described as created (instance 1.3,
    // `enabled` from `create_device`), and outlive everything of the module (`run` drops the
    // host last).
    let ctx = unsafe {
        Context::from_host(HostDevice {
            entry: host.entry.clone(),
            instance: host.instance.clone(),
            instance_api_version: vk::API_VERSION_1_3,
            physical_device: host.physical_device,
            device: host.device.clone(),
            enabled: host.enabled,
            queue_family: host.queue_family,
            allocator: host
                .allocator
                .clone()
                .expect("alive until the host is dropped"),
            debug_utils: config.validate,
        })?
    };
    let scene = Scene::builtin("default")?;
    let d = scene.defaults;
    let camera = d.camera();
    let moving: Vec<usize> = scene
        .objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.name == "sphere" || o.name == "torus")
        .map(|(i, _)| i)
        .collect();

    // The grid covers the scene and the movers' paths.
    let mut bounds = scene.bounds();
    bounds.min -= DVec3::splat(0.8);
    bounds.max += DVec3::splat(0.8);
    let mut module = AoModule::new(
        &ctx,
        &ModuleDesc {
            bounds,
            radius: d.radius,
            voxels_per_radius: 4.0,
            width: config.width,
            height: config.height,
            output_format: vk::Format::R16_UNORM,
            frames_in_flight: config.frames_in_flight,
            layout: Default::default(),
            ao_scale: AoScale::Full,
            count_loads: false,
            bent_normal_format: None,
            albedo: None,
            cascade: Default::default(),
            estimator: slicemap_ao::Estimator::default(),
            // The grid centred on `bounds` (`LatticePlanes::heaviest` would put the floor on a
            // voxel face).
            lattice_planes: slicemap_ao::LatticePlanes::NONE,
        },
    )?;
    let geometry = SceneGeometry::new(&ctx, &scene)?;
    let mut ids: Vec<ObjectId> = Vec::new();
    for i in 0..geometry.objects.len() {
        let motion = if moving.contains(&i) {
            Motion::Dynamic
        } else {
            Motion::Static
        };
        let desc = geometry.object_desc(i, motion, module.grid());
        // SAFETY: the geometry's buffers live until after the module (dropped in reverse order).
        ids.push(unsafe { module.add_object(desc)? });
    }
    let rest = geometry.rest_transforms();

    let dev = &host.device;
    let extent = vk::Extent2D {
        width: config.width,
        height: config.height,
    };
    let mut frames = Vec::new();
    for _ in 0..config.frames_in_flight {
        let pool = unsafe {
            dev.create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(host.queue_family),
                None,
            )
        }
        .map_err(vk_err("vkCreateCommandPool"))?;
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        let cmd = unsafe { dev.allocate_command_buffers(&alloc) }
            .map_err(vk_err("vkAllocateCommandBuffers"))?[0];
        let fence = unsafe { dev.create_fence(&vk::FenceCreateInfo::default(), None) }
            .map_err(vk_err("vkCreateFence"))?;
        frames.push(HostFrame {
            pool,
            cmd,
            fence,
            gbuffer: GBufferPass::new(&ctx, extent)?,
            readback: Buffer::new(
                &ctx,
                "host readback",
                extent.width as u64 * extent.height as u64 * 2,
                vk::BufferUsageFlags::TRANSFER_DST,
                MemoryLocation::GpuToCpu,
            )?,
            pending_png: None,
            submitted: false,
        });
    }

    let mut report = HostReport {
        timings: Vec::new(),
        pngs: Vec::new(),
        png_means: Vec::new(),
        validation: None,
    };
    let result = (|| -> Result<()> {
        for f in 0..config.frames + config.frames_in_flight as u32 {
            let slot = f as usize % config.frames_in_flight;
            // The slot's previous frame: wait for it, then take its results (a frame later).
            {
                let fr = &mut frames[slot];
                if fr.submitted {
                    unsafe { dev.wait_for_fences(&[fr.fence], true, u64::MAX) }
                        .map_err(vk_err("vkWaitForFences"))?;
                    unsafe { dev.reset_fences(&[fr.fence]) }.map_err(vk_err("vkResetFences"))?;
                    fr.submitted = false;
                    report.timings.push(module.timings(slot)?);
                    if let (Some(n), Some((_, dir))) = (fr.pending_png.take(), &config.png) {
                        let ao: Vec<f32> = fr
                            .readback
                            .mapped()?
                            .chunks_exact(2)
                            .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f32 / 65535.0)
                            .collect();
                        report
                            .png_means
                            .push(ao.iter().map(|a| *a as f64).sum::<f64>() / ao.len() as f64);
                        let path = dir.join(format!("frame{n:04}.png"));
                        slicemap_ao::tooling::png::write_ao(
                            &path,
                            config.width,
                            config.height,
                            &ao,
                        )?;
                        report.pngs.push(path);
                    }
                }
            }
            if f >= config.frames {
                continue; // draining the frames in flight
            }

            // Animate: the movers go round, on the module's side and the host's alike.
            let t = f as f64 / 60.0;
            let mut transforms = rest.clone();
            for (k, &i) in moving.iter().enumerate() {
                let a = std::f64::consts::TAU * (t * 0.25 + k as f64 * 0.5);
                let offset = DVec3::new(a.cos() - 1.0, 0.0, a.sin()) * 0.6;
                transforms[i] = DMat4::from_translation(offset) * rest[i];
                module.set_transform(ids[i], transforms[i])?;
            }

            let fr = &mut frames[slot];
            let cmd = fr.cmd;
            unsafe {
                dev.reset_command_pool(fr.pool, vk::CommandPoolResetFlags::empty())
                    .map_err(vk_err("vkResetCommandPool"))?;
                dev.begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(vk_err("vkBeginCommandBuffer"))?;
            }
            // SAFETY: `cmd` is recording and the slot's previous submission was waited for; the
            // frame goes to this host's one queue.
            unsafe {
                module.begin_frame(cmd, slot)?;
                module.record_voxelize(cmd, slot)?;
                module.record_repack(cmd, slot)?;
            }

            // The host's G-buffer pass (reversed Z, infinite far plane), with its barriers: its
            // writes are visible to the module's AO pass, which samples them.
            let aspect = config.width as f64 / config.height as f64;
            let projection = camera.projection(aspect, 0.05);
            // SAFETY: `cmd` is recording; the slot's G-buffer and the geometry outlive its frame.
            let inputs = unsafe {
                fr.gbuffer
                    .record_for_ao(cmd, &geometry, &transforms, camera.view(), projection)
            };
            // SAFETY: the slot's G-buffer views live in `frames`, in the state `inputs` names.
            unsafe { module.record_ao(cmd, slot, &inputs, None)? };
            if let Some((every, _)) = &config.png {
                if f % every == 0 {
                    // SAFETY: inside the open frame; the readback lives in `frames`.
                    unsafe {
                        module.record_ao_readback(
                            cmd,
                            slot,
                            fr.readback.handle(),
                            0,
                            fr.readback.size(),
                        )?
                    };
                    fr.pending_png = Some(f);
                }
            }
            unsafe {
                dev.end_command_buffer(cmd)
                    .map_err(vk_err("vkEndCommandBuffer"))?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
                dev.queue_submit2(host.queue, &submit, fr.fence)
                    .map_err(vk_err("vkQueueSubmit2"))?;
            }
            fr.submitted = true;
            module.frame_submitted(slot)?;
        }
        Ok(())
    })();
    unsafe {
        let _ = dev.device_wait_idle();
        for fr in &frames {
            dev.destroy_fence(fr.fence, None);
            dev.destroy_command_pool(fr.pool, None);
        }
    }
    result.map(|_| report)
}

/// Milliseconds of a pass over the frames that recorded it.
pub fn median(timings: &[PassTimings], pass: Pass) -> Option<f64> {
    let mut v: Vec<f64> = timings.iter().filter_map(|t| t.get(pass)).collect();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}
