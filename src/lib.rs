//! slicemap-ao: dynamic ambient occlusion from a solid slicemap (Cox and Kautz, "Dynamic
//! Ambient Occlusion from Volumetric Proxies"), in explicit Vulkan through ash.
//!
//! Four passes, each recorded into a command buffer the host hands in: voxelize (an XOR raster
//! into RGBA32UI slabs, OR-merged across overlap layers), repack (slabs to the layout the AO
//! pass reads), AO (per pixel, over the host's depth and normals, the cosine-weighted
//! visibility within 2R or the tangent sphere's empty fraction) and upsample (the AO pass's
//! samples to the output: half resolution, and the cosine estimator's interleaved directions).
//! [`AoModule`] wires them together with their barriers and timestamps, and, for scenes one
//! grid cannot hold, keeps cascade levels ([`Cascade`]) placed over what the view sees.
//!
//! # One public door
//!
//! A host names everything from the crate root. The passes and the Vulkan plumbing are the
//! module's: their recording is reached only through [`AoModule`]'s `unsafe` `record_*`
//! functions, whose `# Safety` sections say what the host promises.
//!
//! ```compile_fail
//! // The AO pass's own recording is not reachable from a host crate.
//! use slicemap_ao::passes::ao::AoPass;
//! ```
//!
//! ```compile_fail
//! // Nor are the barrier helpers that record into a raw command buffer.
//! slicemap_ao::vk::barrier::record(todo!(), todo!(), &[], &[]);
//! ```
//!
//! # Architecture
//!
//! ```text
//! src/
//! ├── vk/            Vulkan plumbing, nothing of slicemaps: context (instance, device,
//! │                  allocator, or the host's), resources, barriers, pipelines and descriptor
//! │                  sets, timestamps, debug names, validation, one-shot submission
//! ├── passes/        one pass a file, its shaders in glsl/ under the same name:
//! │                  voxelize (+ voxelize_surface), repack, ao (+ ao_cosine), upsample
//! ├── desc/          what a host describes, plain values: the module, its objects and
//! │                  meshes, a frame's inputs and target, the estimator, layout and budget
//! ├── module/        AoModule, the engine-facing module: objects, frame (recording and
//! │                  barriers), the host shaders' query sets, timings
//! ├── grid.rs        the voxel grid and the world-to-voxel mapping
//! ├── cascade.rs     cascade levels within a memory budget, placed by the view
//! ├── bounds.rs      boxes and overlap layers
//! ├── error.rs       the error type
//! └── tooling/       feature "tooling": never imported by the core
//!     ├── host/      SlicemapAo, a standalone host with its own G-buffer pass and submission
//!     ├── scene/     CPU meshes, OBJ loading, built-in scenes, open-mesh detection
//!     ├── reference/ CPU references: the voxelizer's, exact and ray-traced AO, the cosine model
//!     ├── baselines/ SSAO and GTAO over the same G-buffer
//!     ├── camera.rs, png.rs, animation.rs, report.rs
//! main.rs            the command line (feature "cli")
//! ```
//!
//! With `default-features = false` the crate is the core alone (ash, gpu-allocator, glam,
//! thiserror); the default features add the tooling and the command line.
//!
//! # In an engine
//!
//! The host creates its own device, with the features and extension in
//! [`REQUIRED_FEATURES`], and hands it in, saying what it enabled; each frame, once it has
//! waited for the slot's fence, it opens the frame with [`AoModule::begin_frame`], records
//! [`AoModule::record_frame`] into its command buffer after its G-buffer pass, submits, and
//! tells the module with [`AoModule::frame_submitted`]; it reads [`AoModule::timings`] a frame
//! later.
//!
//! ```no_run
//! use ash::vk;
//! use glam::{DMat4, DVec3};
//! use slicemap_ao::{
//!     Aabb, AoInputs, AoModule, Context, HostDevice, MeshRef, ModuleDesc, Motion,
//!     NormalEncoding, NormalSpace, ObjectDesc, Pass,
//! };
//!
//! # fn frame_loop(
//! #     host: HostDevice,
//! #     vertex_buffer: vk::Buffer,
//! #     vertex_count: u32,
//! #     cmds: [vk::CommandBuffer; 2],
//! #     depth_views: [vk::ImageView; 2],
//! #     normal_views: [vk::ImageView; 2],
//! #     view: DMat4,
//! #     projection: DMat4,
//! # ) -> slicemap_ao::Result<()> {
//! // The host keeps ownership of its instance, device and allocator, and says what it
//! // enabled (`host.enabled`: at least `EnabledFeatures::REQUIRED`).
//! debug_assert!(host.enabled.missing().is_empty());
//! // SAFETY: the host's objects are valid, described truthfully, and outlive the module.
//! let ctx = unsafe { Context::from_host(host)? };
//! // R = 0.5 over a 20 x 3 x 20 box at 1920 x 1080, with the defaults (K = 4, R8_UNORM, two
//! // frames in flight, the cosine estimator).
//! let bounds = Aabb { min: DVec3::new(-10.0, 0.0, -10.0), max: DVec3::new(10.0, 3.0, 10.0) };
//! let mut module = AoModule::new(&ctx, &ModuleDesc::new(bounds, 0.5, 1920, 1080))?;
//! // A unit cube in the host's vertex buffer (position first, 32-byte vertices), read in place.
//! // SAFETY: the buffer is the device's, a VERTEX_BUFFER of `vertex_count` vertices, alive
//! // until the object is removed and its frames completed.
//! let cube = unsafe { module.add_object(ObjectDesc {
//!     name: "cube".into(),
//!     mesh: MeshRef {
//!         vertex_buffer,
//!         vertex_offset: 0,
//!         vertex_stride: 32,
//!         position_format: vk::Format::R32G32B32_SFLOAT,
//!         indices: None,
//!         first: 0,
//!         count: vertex_count,
//!         base_vertex: 0,
//!     },
//!     world_from_object: DMat4::IDENTITY,
//!     bounds: Aabb { min: DVec3::splat(-0.5), max: DVec3::splat(0.5) },
//!     motion: Motion::Dynamic,
//!     surface: false,
//!     thin_solid_thickness: None,
//!     mean_thickness: None,
//! })? };
//! for frame in 0..100u32 {
//!     let slot = frame as usize % 2;
//!     // Here the host has waited for this slot's previous submission (its fence): the
//!     // timings of the frame recorded into the slot two frames ago are ready.
//!     if frame >= 2 {
//!         let t = module.timings(slot)?;
//!         println!("AO pass: {:?} ms", t.get(Pass::Ao));
//!     }
//!     let offset = DVec3::new(0.0, 0.5, frame as f64 * 0.01);
//!     module.set_transform(cube, DMat4::from_translation(offset))?;
//!     // The host begins cmds[slot], draws its G-buffer and makes the depth and normal writes
//!     // visible to fragment-shader reads, then:
//!     let inputs = AoInputs {
//!         depth: depth_views[slot],
//!         depth_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
//!         normal: normal_views[slot],
//!         normal_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
//!         normal_encoding: NormalEncoding::Xyz,
//!         normal_space: NormalSpace::World,
//!         view,
//!         projection,
//!         reversed_z: true,
//!     };
//!     // SAFETY: cmds[slot] is recording, its slot's previous submission completed, and the
//!     // G-buffer views live until this frame completes.
//!     unsafe {
//!         module.begin_frame(cmds[slot], slot)?;
//!         module.record_frame(cmds[slot], slot, &inputs)?;
//!     }
//!     // module.ao_image(slot) now holds colour-attachment writes in COLOR_ATTACHMENT_OPTIMAL:
//!     // the host adds its barrier before sampling it, ends cmds[slot] and submits it; then:
//!     module.frame_submitted(slot)?;
//! }
//! # Ok(())
//! # }
//! ```
//!
//! # Standalone
//!
//! [`tooling::SlicemapAo`] (feature "tooling") hosts the module for one scene with its own
//! G-buffer and a submit-and-wait per frame: the command line, the tests and the report use it.

#![warn(missing_docs)]
#![warn(unnameable_types)]
// The core's crate-private helpers include CPU mirrors of the shaders and pipeline kinds that
// only the tooling calls: without it they are unused, not dead.
#![cfg_attr(not(feature = "tooling"), allow(dead_code))]

/// The README's code, compiled as doctests (its embedding snippet).
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

mod bounds;
mod cascade;
mod desc;
mod error;
mod grid;
mod module;
mod passes;
#[cfg(feature = "tooling")]
pub mod tooling;
mod vk;

mod shaders {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

// The crates a host's types come from, at the versions this crate builds with.
pub use ash;
pub use gpu_allocator;

pub use bounds::Aabb;
pub use cascade::{Cascade, ColumnRect, Piece, Placement};
pub use desc::{
    AoInputs, AoScale, AoTarget, BrickShape, CascadeDesc, Estimator, IndexRef, MeshRef, ModuleDesc,
    Motion, NormalEncoding, NormalSpace, ObjectDesc, SlicemapLayout, DEPTH_INPUT_LAYOUTS,
    MAX_LEVELS, NORMAL_INPUT_LAYOUTS, POSITION_FORMATS,
};
pub use error::{Error, Result};
pub use grid::{GridLimits, LatticePlanes, SliceGrid, MAX_SLICES};
pub use module::{
    AoModule, ObjectId, Pass, PassTimings, QueryBindings, GLSL_INCLUDE_DIR, QUERY_STAGES,
};
pub use passes::ao::{multi_bounce, LoadCount, AO_FORMATS, BENT_NORMAL_FORMATS};
pub use vk::validation::{ValidationCounts, ValidationLog, ValidationMessage, ALLOW_LIST};
pub use vk::{
    create_allocator, create_device, Context, ContextDesc, EnabledFeatures, HostDevice,
    REQUIRED_FEATURES,
};
