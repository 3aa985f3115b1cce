//! A host engine that embeds slicemap-ao's core alone (no `tooling` feature), naming only the
//! crate root: its own instance (with `--validate`, the Khronos validation layer with
//! synchronization validation, and a messenger that counts its messages), device, gpu-allocator,
//! vertex buffer and G-buffer pipeline (dynamic rendering, reversed-Z D32 depth, RGBA16F world
//! normals), two frames in flight, and every state docs/embedding.md names for the depth and
//! normal inputs and the slot's AO image, each reached by a barrier of its own. Sixty frames of
//! a slab with three boxes, one of them moving. Exits non-zero on any validation message, or
//! when the boxes occlude nothing (or everything). The engine's plumbing, shared with
//! examples/forward_query.rs, is in `engine/mod.rs`.
//!
//! `cargo run --release --no-default-features --example core_host -- --validate`

mod engine;

use engine::{Camera, Host, SceneObject, Slot, VkCall, COLOR_ATTACHMENT, COPY_SOURCE};
use engine::{FRAMES, HEIGHT, READ_BY_MODULE, SLOTS, WIDTH};
use slicemap_ao::ash::vk;
use slicemap_ao::gpu_allocator::MemoryLocation;
use slicemap_ao::{create_device, AoModule, Error, Pass, PassTimings, Result};
use slicemap_ao::{DEPTH_INPUT_LAYOUTS, NORMAL_INPUT_LAYOUTS};

fn texel_bytes(format: vk::Format) -> Result<u64> {
    match format {
        vk::Format::R8_UNORM => Ok(1),
        vk::Format::R16_UNORM => Ok(2),
        f => Err(Error::InvalidArgument(format!("AO format {f:?}"))),
    }
}

fn decode(format: vk::Format, bytes: &[u8]) -> Vec<f64> {
    if format == vk::Format::R16_UNORM {
        bytes
            .chunks_exact(2)
            .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f64 / 65535.0)
            .collect()
    } else {
        bytes.iter().map(|b| *b as f64 / 255.0).collect()
    }
}

/// What the run measured.
struct Summary {
    device: String,
    timings: Vec<PassTimings>,
    mean_ao: f64,
    darker_than_0_9: usize,
    black: usize,
    pixels: usize,
}

fn run(validate: bool) -> Result<Summary> {
    // Exactly the module's features and extension, and what it enabled; an engine with
    // features of its own enables REQUIRED_FEATURES in its own vkCreateDevice instead (as
    // examples/forward_query.rs does).
    let mut host = Host::new(c"core_host", validate, create_device)?;
    let mut slots = (0..SLOTS)
        .map(|s| host.slot(s))
        .collect::<Result<Vec<_>>>()?;
    let desc = engine::module_desc();
    let readback_size = WIDTH as u64 * HEIGHT as u64 * texel_bytes(desc.output_format)?;
    let readback = host.buffer(
        "core_host AO readback",
        readback_size,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )?;

    // SAFETY: the context and module are dropped at the end of this function, `host` after
    // them.
    let ctx = unsafe { host.context()? };
    let mut module = AoModule::new(&ctx, &desc)?;
    // SAFETY: as the context.
    let mut objects = unsafe { engine::add_scene(&mut host, &mut module, "core_host vertices")? };

    let mut timings = Vec::new();
    let recorded = record_all(
        &host,
        &mut module,
        &mut slots,
        &mut objects,
        readback,
        &mut timings,
    );
    // Whatever happened, nothing of the module may be executing when it is dropped.
    unsafe { host.device.device_wait_idle() }.vk("vkDeviceWaitIdle")?;
    recorded?;
    // The device is idle: the last frame of each slot completed, its timings are ready.
    for (s, slot) in slots.iter().enumerate() {
        if slot.in_flight {
            timings.push(module.timings(s)?);
        }
    }
    drop(module);
    drop(ctx);

    let ao: Vec<f64> = decode(desc.output_format, host.mapped(readback)?);
    Ok(Summary {
        device: host.device_name(),
        timings,
        mean_ao: ao.iter().sum::<f64>() / ao.len() as f64,
        darker_than_0_9: ao.iter().filter(|a| **a < 0.9).count(),
        black: ao.iter().filter(|a| **a == 0.0).count(),
        pixels: ao.len(),
    })
}

/// The frames: the host's G-buffer, the module's frame on it, the AO taken to a copy (the
/// last frame's into `readback`).
fn record_all(
    host: &Host,
    module: &mut AoModule,
    slots: &mut [Slot],
    objects: &mut [SceneObject],
    readback: vk::Buffer,
    timings: &mut Vec<PassTimings>,
) -> Result<()> {
    let camera = Camera::new();
    for frame in 0..FRAMES {
        let s = frame as usize % SLOTS;
        let slot = &mut slots[s];
        if host.wait(slot)? {
            // The slot's last frame completed: its timestamps are ready, before the slot
            // records again.
            timings.push(module.timings(s)?);
        }
        engine::move_mover(module, objects, frame)?;
        let cmd = host.begin(slot)?;
        // The module's reads of the slot's last frame are the last of the depth too.
        host.record_gbuffer(cmd, slot, objects, &camera, READ_BY_MODULE);

        // Every layout the contract accepts, one a frame: an engine picks one; cycling shows
        // each is read clean.
        let depth_layout = DEPTH_INPUT_LAYOUTS[frame as usize % DEPTH_INPUT_LAYOUTS.len()];
        let normal_layout = NORMAL_INPUT_LAYOUTS[frame as usize % NORMAL_INPUT_LAYOUTS.len()];
        let inputs = host.module_inputs(cmd, slot, &camera, depth_layout, normal_layout);
        // SAFETY: `cmd` is recording, outside a render pass, goes to the context's queue;
        // the slot's previous submission completed (its fence); the views are in the
        // states `inputs` names and live in `host` until after the module.
        unsafe {
            module.begin_frame(cmd, s)?;
            module.record_frame(cmd, s, &inputs)?;
        }

        let ao = module.ao_image(s)?.image;
        // The module's colour-attachment writes of the AO before the copy (an engine's
        // compositing pass would take it to SHADER_READ_ONLY for its fragment shader).
        engine::pipeline_barrier(
            &host.device,
            cmd,
            &[engine::transition(
                ao,
                vk::ImageAspectFlags::COLOR,
                COLOR_ATTACHMENT,
                COPY_SOURCE,
            )],
            &[],
        );
        if frame == FRAMES - 1 {
            host.record_readback(cmd, ao, readback);
        }
        host.submit(slot)?;
        module.frame_submitted(s)?;
    }
    Ok(())
}

fn main() {
    let validate = engine::validate_arg("core_host");
    let summary = engine::or_exit(run(validate));
    println!("device: {}", summary.device);
    println!("frames: {FRAMES}, {SLOTS} in flight, {WIDTH}x{HEIGHT}");
    match PassTimings::median(&summary.timings).get(Pass::Ao) {
        Some(ms) => println!(
            "AO pass: {ms:.3} ms (median of {} frames)",
            summary.timings.len()
        ),
        None => println!("AO pass: no timings"),
    }
    println!(
        "last frame: mean AO {:.4}, {} of {} pixels darker than 0.9",
        summary.mean_ao, summary.darker_than_0_9, summary.pixels
    );
    let failure = if summary.darker_than_0_9 == 0 {
        Some("no pixel is darker than 0.9: the boxes occlude nothing".to_string())
    } else if summary.black == summary.pixels {
        Some("every AO pixel is black".to_string())
    } else {
        None
    };
    // After `run`: everything is destroyed, messages of the vkDestroy* calls are counted too.
    engine::finish(validate, failure);
}
