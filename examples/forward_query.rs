//! A host engine that embeds slicemap-ao's core alone (no `tooling` feature), naming only the
//! crate root, and shades a transparent forward pass of its own with the module's occlusion
//! queries (`glsl/include/slicemap_ao.glsl`). As examples/core_host.rs: its own instance (with
//! `--validate`, the Khronos validation layer with synchronization validation and a messenger
//! that counts its messages), gpu-allocator and G-buffer pass, two frames in flight, sixty
//! frames of a slab with three boxes, one of them moving; its own vkCreateDevice, with the
//! module's `REQUIRED_FEATURES` and `vertexPipelineStoresAndAtomics` of its own. After each
//! frame's `record_frame`, `AoModule::query_bindings` records the barrier that makes the
//! slicemap readable and hands over the slot's query set (set 0 of the forward pipeline); the
//! pass then alpha-blends into an RGBA8 target, depth-tested against the G-buffer depth in a
//! read-only layout, a glass pane whose fragment shader calls `slicemap_ao`, and 256
//! camera-facing particle quads (no vertex buffer) whose vertex shader calls
//! `slicemap_ao_point` at their centre and writes it to a storage buffer. Exits non-zero on any
//! validation message, or unless a particle in free air reads exactly 1, one inside a box under
//! 0.1, the particles just above the slab darker on average than those high above it, and the
//! glass drawn at its centre pixel. The engine's plumbing, shared with examples/core_host.rs,
//! is in `engine/mod.rs`.
//!
//! `cargo run --release --no-default-features --example forward_query -- --validate`

mod engine;

use engine::{buffer_barrier, pipeline_barrier, transition, Access, Camera, Host, Owned};
use engine::{PipelineDesc, SceneObject, Slot, State, VkCall, COLOR_ATTACHMENT, COPY_SOURCE};
use engine::{FRAGMENT_TESTS, FRAMES, HEIGHT, HOST_READ, READ_BY_MODULE, SLOTS, WIDTH};
use glam::Vec3;
use slicemap_ao::ash::{self, vk};
use slicemap_ao::gpu_allocator::MemoryLocation;
use slicemap_ao::{AoModule, EnabledFeatures, Error, QueryBindings, Result};

const COLOR_FORMAT: vk::Format = vk::Format::R8G8B8A8_UNORM;
/// Particles, the two probes of the check first.
const PARTICLES: u32 = 256;
/// A particle's half size, in world units.
const PARTICLE_HALF_SIZE: f32 = 0.04;

const FORWARD_VERT: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/forward_query_vert.spv"));
const FORWARD_FRAG: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/forward_query_frag.spv"));

/// The host's device: the module's features and extension (`REQUIRED_FEATURES`, which
/// `EnabledFeatures::REQUIRED` then describes) and the host's own, `vertexPipelineStoresAndAtomics`
/// (the particles' vertex shader writes their AO to a storage buffer).
fn create_host_device(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    queue_family: u32,
) -> Result<(ash::Device, EnabledFeatures)> {
    let supported = unsafe { instance.get_physical_device_features(physical_device) };
    if supported.vertex_pipeline_stores_and_atomics != vk::TRUE {
        return Err(Error::Unsupported(
            "the device lacks vertexPipelineStoresAndAtomics".into(),
        ));
    }
    let extensions = [ash::khr::push_descriptor::NAME.as_ptr()];
    let priorities = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(queue_family)
        .queue_priorities(&priorities)];
    let v10 = vk::PhysicalDeviceFeatures::default()
        .logic_op(true)
        .shader_storage_image_extended_formats(true)
        .vertex_pipeline_stores_and_atomics(true);
    let mut v12 = vk::PhysicalDeviceVulkan12Features::default().host_query_reset(true);
    let mut v13 = vk::PhysicalDeviceVulkan13Features::default()
        .dynamic_rendering(true)
        .synchronization2(true)
        .maintenance4(true);
    let info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queues)
        .enabled_extension_names(&extensions)
        .enabled_features(&v10)
        .push_next(&mut v12)
        .push_next(&mut v13);
    let device =
        unsafe { instance.create_device(physical_device, &info, None) }.vk("vkCreateDevice")?;
    Ok((device, EnabledFeatures::REQUIRED))
}

/// The forward target once the slot's last frame wrote it: those writes ordered before the
/// next clear, contents no longer needed.
const COLOR_WRITTEN: State = State {
    layout: vk::ImageLayout::UNDEFINED,
    ..COLOR_ATTACHMENT
};

/// The depth as the module reads it: in DEPTH_READ_ONLY_OPTIMAL, which the forward pass's
/// read-only depth attachment uses too (no layout change between them).
const DEPTH_INPUT_LAYOUT: vk::ImageLayout = vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL;
const NORMAL_INPUT_LAYOUT: vk::ImageLayout = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;

/// The module's reads of the depth, where they end (the fragment stage: it orders its compute
/// reads before it); reads, nothing to make available.
const DEPTH_READ_BY_MODULE: State = State {
    layout: DEPTH_INPUT_LAYOUT,
    ..READ_BY_MODULE
};

/// Tested against by the forward pass (load op LOAD, store op NONE: no write).
const DEPTH_TESTED: State = State {
    stage: FRAGMENT_TESTS,
    access: vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ,
    layout: DEPTH_INPUT_LAYOUT,
};

/// The depth once the slot's last frame was done with it: the forward pass's tests were its
/// last reads (after the module's); nothing to make available, contents no longer needed.
const DEPTH_DONE: State = State {
    stage: FRAGMENT_TESTS,
    access: vk::AccessFlags2::NONE,
    layout: vk::ImageLayout::UNDEFINED,
};

/// The particles' vertex-shader accesses: the centres read, the AO written.
const PARTICLES_IN_VERTEX_SHADER: Access = (
    vk::PipelineStageFlags2::VERTEX_SHADER,
    vk::AccessFlags2::from_raw(
        vk::AccessFlags2::SHADER_STORAGE_READ.as_raw()
            | vk::AccessFlags2::SHADER_STORAGE_WRITE.as_raw(),
    ),
);

/// What a frame slot has besides the engine's `Slot`: the forward target and the particles.
struct Target {
    color: vk::Image,
    color_view: vk::ImageView,
    /// One vec4 a particle: its centre (xyz, the host's) and the AO there (w, the vertex
    /// shader's); host-visible.
    particles: vk::Buffer,
}

/// The check's probes: a particle in free air (more than 2R from any solid, inside the grid),
/// and one inside the tall box.
const FREE_PROBE: [f32; 4] = [-2.5, 1.45, 2.5, 0.0];
const INSIDE_PROBE: [f32; 4] = [-1.0, 0.75, -0.6, 0.0];
/// The glass pane: an axis-aligned rectangle in the plane z = -1.8, behind the boxes, standing
/// on the slab.
const GLASS_MIN: [f32; 3] = [-2.2, 0.0, -1.8];
const GLASS_MAX: [f32; 3] = [2.2, 1.4, -1.8];

/// The particles' centres: the two probes, then the rest scattered over the slab, from 0.02 to
/// 1.5 above it (a fixed xorshift sequence).
fn particle_centres() -> Vec<[f32; 4]> {
    let mut state = 0x9e37_79b9u32;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32
    };
    let mut centres = vec![FREE_PROBE, INSIDE_PROBE];
    while centres.len() < PARTICLES as usize {
        centres.push([
            next() * 5.2 - 2.6,
            0.02 + next() * 1.48,
            next() * 5.2 - 2.6,
            0.0,
        ]);
    }
    centres
}

/// What the run read back.
struct Summary {
    device: String,
    /// The AO each particle's vertex shader queried at its centre, in the last frame.
    particles: Vec<[f32; 4]>,
    /// The forward target's pixel at the glass pane's centre, and where it is.
    glass_pixel: [u8; 4],
    glass_at: (u32, u32),
    /// Pixels the forward pass covered (alpha above 0).
    covered: usize,
}

fn run(validate: bool) -> Result<Summary> {
    let mut host = Host::new(c"forward_query", validate, create_host_device)?;
    let centres = particle_centres();
    let centre_bytes: &[u8] = bytemuck::cast_slice(&centres);
    let mut slots = Vec::new();
    let mut targets = Vec::new();
    for s in 0..SLOTS {
        slots.push(host.slot(s)?);
        let (color, color_view) = host.image(
            &format!("forward colour {s}"),
            COLOR_FORMAT,
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageAspectFlags::COLOR,
        )?;
        let particles = host.buffer(
            &format!("particles {s}"),
            centre_bytes.len() as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuToCpu,
        )?;
        // The centres, written before the first submission (which makes them visible).
        host.mapped(particles)?[..centre_bytes.len()].copy_from_slice(centre_bytes);
        targets.push(Target {
            color,
            color_view,
            particles,
        });
    }
    let readback = host.buffer(
        "forward colour readback",
        WIDTH as u64 * HEIGHT as u64 * 4,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )?;

    // SAFETY: the context and module are dropped at the end of this function, `host` after
    // them.
    let ctx = unsafe { host.context()? };
    let mut module = AoModule::new(&ctx, &engine::module_desc())?;
    // SAFETY: as the context.
    let mut objects =
        unsafe { engine::add_scene(&mut host, &mut module, "forward_query vertices")? };

    // The forward pipeline: the module's query set at set 0 (SLICEMAP_AO_SET in the shaders),
    // the particle buffer pushed at set 1, the camera in 128 bytes of push constants. (The
    // module's set layout is only read while the pipeline layout is created.)
    let binding = [vk::DescriptorSetLayoutBinding::default()
        .binding(0)
        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
        .descriptor_count(1)
        .stage_flags(vk::ShaderStageFlags::VERTEX)];
    let info = vk::DescriptorSetLayoutCreateInfo::default()
        .flags(vk::DescriptorSetLayoutCreateFlags::PUSH_DESCRIPTOR_KHR)
        .bindings(&binding);
    let particle_set = unsafe { host.device.create_descriptor_set_layout(&info, None) }
        .vk("vkCreateDescriptorSetLayout")?;
    host.own(Owned::SetLayout(particle_set));
    let forward_layout = host.pipeline_layout(&[module.query_set_layout(), particle_set], 128)?;
    // No vertex input (triangle strips); depth tested, not written; "over": colour by the
    // source's alpha, alpha accumulating coverage.
    let forward = PipelineDesc {
        vert: FORWARD_VERT,
        frag: FORWARD_FRAG,
        vertex_buffer: false,
        depth_write: false,
        blend: vk::PipelineColorBlendAttachmentState::default()
            .color_write_mask(vk::ColorComponentFlags::RGBA)
            .blend_enable(true)
            .src_color_blend_factor(vk::BlendFactor::SRC_ALPHA)
            .dst_color_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
            .color_blend_op(vk::BlendOp::ADD)
            .src_alpha_blend_factor(vk::BlendFactor::ONE)
            .dst_alpha_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
            .alpha_blend_op(vk::BlendOp::ADD),
        color_format: COLOR_FORMAT,
    };
    let forward_pipeline = host.pipeline(forward_layout, &forward)?;

    let frames = Frames {
        host: &host,
        push_descriptor: ash::khr::push_descriptor::Device::new(host.instance(), &host.device),
        forward: (forward_layout, forward_pipeline),
        camera: Camera::new(),
        readback,
    };
    let recorded = frames.record_all(&mut module, &mut slots, &targets, &mut objects);
    let clip_from_world = frames.camera.clip_from_world();
    // Whatever happened, nothing of the module may be executing when it is dropped.
    unsafe { host.device.device_wait_idle() }.vk("vkDeviceWaitIdle")?;
    recorded?;
    drop(module);
    drop(ctx);

    // The last frame's slot: its particles' AO and its forward target.
    let last = &targets[(FRAMES as usize - 1) % SLOTS];
    let particles = host.mapped(last.particles)?[..centre_bytes.len()]
        .chunks_exact(16)
        .map(bytemuck::pod_read_unaligned)
        .collect();
    // The pixel the pane's centre lands on (the pane is in front of the camera); off screen,
    // none (and the check fails).
    let centre = (Vec3::from(GLASS_MIN) + Vec3::from(GLASS_MAX)).as_dvec3() / 2.0;
    let ndc = clip_from_world.project_point3(centre);
    let x = ((ndc.x * 0.5 + 0.5) * WIDTH as f64).floor();
    let y = ((ndc.y * 0.5 + 0.5) * HEIGHT as f64).floor();
    let on_screen = (0.0..WIDTH as f64).contains(&x) && (0.0..HEIGHT as f64).contains(&y);
    let glass_at = (x as u32, y as u32);
    let device = host.device_name();
    let image = host.mapped(readback)?;
    let texel = 4 * (glass_at.1 * WIDTH + glass_at.0) as usize;
    Ok(Summary {
        device,
        particles,
        glass_pixel: match on_screen {
            true => image[texel..texel + 4].try_into().unwrap(),
            false => [0; 4],
        },
        glass_at,
        covered: image.chunks_exact(4).filter(|p| p[3] > 0).count(),
    })
}

/// What every frame's recording needs from the host.
struct Frames<'a> {
    host: &'a Host,
    push_descriptor: ash::khr::push_descriptor::Device,
    /// Layout and pipeline of the forward pass.
    forward: (vk::PipelineLayout, vk::Pipeline),
    camera: Camera,
    readback: vk::Buffer,
}

impl Frames<'_> {
    fn record_all(
        &self,
        module: &mut AoModule,
        slots: &mut [Slot],
        targets: &[Target],
        objects: &mut [SceneObject],
    ) -> Result<()> {
        let host = self.host;
        for frame in 0..FRAMES {
            let s = frame as usize % SLOTS;
            let (slot, target) = (&mut slots[s], &targets[s]);
            host.wait(slot)?;
            engine::move_mover(module, objects, frame)?;
            let cmd = host.begin(slot)?;
            // The forward pass's depth tests are the slot's last frame's last reads of the
            // depth (after the module's).
            host.record_gbuffer(cmd, slot, objects, &self.camera, DEPTH_DONE);
            // The depth in the read-only layout the forward pass tests against too.
            let inputs = host.module_inputs(
                cmd,
                slot,
                &self.camera,
                DEPTH_INPUT_LAYOUT,
                NORMAL_INPUT_LAYOUT,
            );
            // SAFETY: `cmd` is recording, outside a render pass, goes to the context's queue;
            // the slot's previous submission completed (its fence); the views are in the
            // states `inputs` names and live in `host` until after the module. The query set
            // is bound only in this slot's command buffer, after the frame's repack and AO.
            // (The slot's AO image is left as handed back: its next frame discards it.)
            let query = unsafe {
                module.begin_frame(cmd, s)?;
                module.record_frame(cmd, s, &inputs)?;
                module.query_bindings(cmd, s)?
            };
            self.record_forward(cmd, slot, target, &query);
            if frame == FRAMES - 1 {
                // The forward pass's colour writes before the copy reads them.
                pipeline_barrier(
                    &host.device,
                    cmd,
                    &[transition(
                        target.color,
                        vk::ImageAspectFlags::COLOR,
                        COLOR_ATTACHMENT,
                        COPY_SOURCE,
                    )],
                    &[],
                );
                host.record_readback(cmd, target.color, self.readback);
            }
            host.submit(slot)?;
            module.frame_submitted(s)?;
        }
        Ok(())
    }

    /// The forward pass, after the module's frame and its query barrier: the glass pane, then
    /// the particles, blended over a cleared target, depth-tested against the G-buffer.
    fn record_forward(
        &self,
        cmd: vk::CommandBuffer,
        slot: &Slot,
        target: &Target,
        query: &QueryBindings,
    ) {
        let d = &self.host.device;
        pipeline_barrier(
            d,
            cmd,
            &[
                // The module's fragment-shader samples of the depth before the forward pass's
                // depth tests; this also makes the G-buffer's depth writes (made available by
                // the barrier before the module) visible to them. Same layout.
                transition(
                    slot.depth,
                    vk::ImageAspectFlags::DEPTH,
                    DEPTH_READ_BY_MODULE,
                    DEPTH_TESTED,
                ),
                // The slot's last frame's colour writes before this frame's clear (old
                // contents discarded).
                transition(
                    target.color,
                    vk::ImageAspectFlags::COLOR,
                    COLOR_WRITTEN,
                    COLOR_ATTACHMENT,
                ),
            ],
            // The slot's last frame's vertex-shader reads and writes of the particles before
            // this frame's.
            &[buffer_barrier(
                target.particles,
                PARTICLES_IN_VERTEX_SHADER,
                PARTICLES_IN_VERTEX_SHADER,
            )],
        );
        let color = [engine::cleared_color(target.color_view)];
        // Read-only: loaded for the test, never written (store op NONE).
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(slot.depth_view)
            .image_layout(DEPTH_TESTED.layout)
            .load_op(vk::AttachmentLoadOp::LOAD)
            .store_op(vk::AttachmentStoreOp::NONE);
        // clip_from_world, the camera's right (w: the particles' half size) and up, the glass
        // pane's corners: 128 bytes.
        let camera = self.camera.view.inverse();
        let (right, up) = (camera.x_axis.truncate(), camera.y_axis.truncate());
        let push: Vec<u8> = self
            .camera
            .clip_from_world()
            .as_mat4()
            .to_cols_array()
            .into_iter()
            .chain(right.as_vec3().extend(PARTICLE_HALF_SIZE).to_array())
            .chain(up.as_vec3().extend(0.0).to_array())
            .chain(GLASS_MIN.into_iter().chain([0.0]))
            .chain(GLASS_MAX.into_iter().chain([0.0]))
            .flat_map(|f| f.to_ne_bytes())
            .collect();
        let buffer = [vk::DescriptorBufferInfo::default()
            .buffer(target.particles)
            .range(vk::WHOLE_SIZE)];
        let write = [vk::WriteDescriptorSet::default()
            .dst_binding(0)
            .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
            .buffer_info(&buffer)];
        let (layout, pipeline) = self.forward;
        let graphics = vk::PipelineBindPoint::GRAPHICS;
        unsafe {
            engine::begin_rendering(d, cmd, pipeline, &color, &depth);
            d.cmd_bind_descriptor_sets(cmd, graphics, layout, 0, &[query.set], &[]);
            self.push_descriptor
                .cmd_push_descriptor_set(cmd, graphics, layout, 1, &write);
            d.cmd_push_constants(cmd, layout, vk::ShaderStageFlags::VERTEX, 0, &push);
            // The glass: vertices 4 to 7; then a strip of 4 a particle.
            d.cmd_draw(cmd, 4, 1, 4, 0);
            d.cmd_draw(cmd, 4, PARTICLES, 0, 0);
            d.cmd_end_rendering(cmd);
        }
        // The particles' AO written by the vertex shader, visible to the host once the fence
        // signals.
        pipeline_barrier(
            d,
            cmd,
            &[],
            &[buffer_barrier(
                target.particles,
                PARTICLES_IN_VERTEX_SHADER,
                HOST_READ,
            )],
        );
    }
}

fn main() {
    let validate = engine::validate_arg("forward_query");
    let summary = engine::or_exit(run(validate));
    let ao = |i: usize| summary.particles[i][3];
    // The scattered particles just above the slab, and those high above it.
    let mean_ao = |keep: fn(f32) -> bool| {
        let picked: Vec<f32> = summary.particles[2..]
            .iter()
            .filter(|p| keep(p[1]))
            .map(|p| p[3])
            .collect();
        (
            picked.iter().sum::<f32>() / picked.len().max(1) as f32,
            picked.len(),
        )
    };
    let (near, near_count) = mean_ao(|y| y < 0.3);
    let (high, high_count) = mean_ao(|y| y > 1.2);
    println!("device: {}", summary.device);
    println!("frames: {FRAMES}, {SLOTS} in flight, {WIDTH}x{HEIGHT}, {PARTICLES} particles");
    println!(
        "particle AO: free air {}, inside the tall box {}, mean {near:.4} of {near_count} below 0.3, {high:.4} of {high_count} above 1.2",
        ao(0),
        ao(1)
    );
    println!(
        "glass centre pixel {:?}: RGBA8 {:?}; {} pixels covered",
        summary.glass_at, summary.glass_pixel, summary.covered
    );
    let failure = if ao(0) != 1.0 {
        Some(format!("the particle in free air reads {}, not 1", ao(0)))
    } else if ao(1) >= 0.1 {
        Some(format!("the particle inside the tall box reads {}", ao(1)))
    } else if near_count == 0 || high_count == 0 || near >= high {
        Some(format!(
            "particles near the slab (mean {near}) are not darker than high above it ({high})"
        ))
    } else if summary.glass_pixel[3] < 100 {
        Some(format!(
            "the glass pane's centre pixel {:?} was not drawn (alpha 0.4)",
            summary.glass_pixel
        ))
    } else {
        None
    };
    // After `run`: everything is destroyed, messages of the vkDestroy* calls are counted too.
    engine::finish(validate, failure);
}
