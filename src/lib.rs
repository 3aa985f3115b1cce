//! slicemap-ao: dynamic ambient occlusion from a solid slicemap (Cox and Kautz, "Dynamic
//! Ambient Occlusion from Volumetric Proxies"), in explicit Vulkan through ash.
//!
//! Three passes, each recorded into a command buffer the caller hands in:
//! [`voxelize::VoxelizePass`] (XOR raster into RGBA32UI slabs, OR-merged across overlap
//! layers), [`repack::RepackPass`] (slabs to an R8_UINT array) and [`ao::AoPass`] (the tangent
//! sphere's empty fraction per pixel, over a G-buffer such as [`gbuffer::GBufferPass`]'s).
//! [`AoModule`] wires them together with their barriers and timestamps; [`SlicemapAo`] hosts it
//! with its own G-buffer and submission, on a standalone [`vk::Context`].
//!
//! # Architecture
//!
//! - [`vk`]: Vulkan plumbing shared by every pass (context, memory, barriers, pipelines,
//!   timestamps, debug names, validation); nothing there knows about slicemaps.
//! - One pass per file: [`voxelize`], [`repack`], [`ao`], and [`gbuffer`] (the standalone
//!   host's G-buffer). A pass records into a command buffer it is given and expects its inputs
//!   in the layouts and accesses its docs state; the caller records the barriers between
//!   passes (described with [`vk::barrier::Access`]).
//! - [`module`]: [`AoModule`], the engine-facing module. It records the voxelize, repack and
//!   AO passes into the host's command buffers, over the host's device
//!   ([`vk::Context::from_host`]), meshes ([`voxelize::MeshRef`]) and G-buffer
//!   ([`ao::AoInputs`]), with frames in flight and cached static objects.
//! - [`renderer`]: [`SlicemapAo`], a standalone host of [`AoModule`] for one scene: it owns the
//!   scene's vertex buffer, a G-buffer and a submit-and-wait per frame, on a context usually
//!   made by [`vk::Context::new`]. The CLI, the tests and [`animation`] use it.
//! - CPU side: [`scene`] (meshes in f64, OBJ and built-in scenes), [`grid`] (the voxel grid and
//!   world-to-voxel mapping), [`camera`], [`reference`](mod@reference) (a CPU voxelizer for
//!   checks), [`png`].
//!
//! # In an engine
//!
//! The host creates its own device, with the features in [`vk::REQUIRED_FEATURES`], and hands
//! it in; each frame it records [`AoModule::record_frame`] into its command buffer after its
//! G-buffer pass, and reads [`AoModule::timings`] a frame later, once it has waited for that
//! slot's fence.
//!
//! ```no_run
//! use ash::vk;
//! use glam::{DMat4, DVec3};
//! use slicemap_ao::passes::ao::{AoInputs, NormalEncoding, NormalSpace};
//! use slicemap_ao::module::{AoModule, ModuleDesc, ModulePass, Motion, ObjectDesc};
//! use slicemap_ao::bounds::Aabb;
//! use slicemap_ao::vk::{Context, HostDevice};
//! use slicemap_ao::passes::voxelize::MeshRef;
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
//! // The host keeps ownership of its instance, device and allocator.
//! let ctx = Context::from_host(host)?;
//! let mut module = AoModule::new(
//!     &ctx,
//!     &ModuleDesc {
//!         bounds: Aabb { min: DVec3::new(-10.0, 0.0, -10.0), max: DVec3::new(10.0, 3.0, 10.0) },
//!         radius: 0.5,
//!         voxels_per_radius: 4.0,
//!         width: 1920,
//!         height: 1080,
//!         output_format: vk::Format::R8_UNORM,
//!         frames_in_flight: 2,
//!     },
//! )?;
//! // A unit cube in the host's vertex buffer (position first, 32-byte vertices), read in place.
//! let cube = module.add_object(ObjectDesc {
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
//! })?;
//! for frame in 0..100u32 {
//!     let slot = frame as usize % 2;
//!     // Here the host has waited for this slot's previous submission (its fence): the
//!     // timings of the frame recorded into the slot two frames ago are ready.
//!     if frame >= 2 {
//!         let t = module.timings(slot)?;
//!         println!("AO pass: {:?} ms", t.get(ModulePass::Ao));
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
//!     module.record_frame(cmds[slot], slot, &inputs)?;
//!     // module.ao_image(slot) now holds colour-attachment writes in COLOR_ATTACHMENT_OPTIMAL:
//!     // the host adds its barrier before sampling it, ends cmds[slot] and submits it.
//! }
//! # Ok(())
//! # }
//! ```
//!
//! # Standalone
//!
//! [`SlicemapAo`] creates everything but the context itself and waits for each frame; AO comes
//! back per pixel, row 0 at the top, 1 = unoccluded.
//!
//! ```
//! use slicemap_ao::vk::{Context, ContextDesc};
//! use slicemap_ao::{Camera, Scene, Settings, SlicemapAo};
//!
//! let ctx = Context::new(&ContextDesc { validate: false })?;
//! let scene = Scene::builtin("plane")?;
//! let d = scene.defaults;
//! let camera = Camera { eye: d.eye, target: d.target, up: d.up, fovy_degrees: d.fovy_degrees };
//! let settings = Settings { radius: d.radius, voxels_per_radius: 4.0, width: 8, height: 8 };
//! let mut renderer = SlicemapAo::new(&ctx, &scene, settings)?;
//! let (ao, timings) = renderer.render(&camera)?;
//! assert_eq!(ao.len(), 8 * 8);
//! assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
//! assert!(timings.total() >= 0.0);
//! # Ok::<(), slicemap_ao::Error>(())
//! ```

#![warn(missing_docs)]

pub mod bounds;
pub mod error;
pub mod grid;
pub mod module;
pub mod passes;
#[cfg(feature = "tooling")]
pub mod tooling;
pub mod vk;

mod shaders {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

pub use error::{Error, Result};
pub use grid::SliceGrid;
pub use module::{AoModule, ModuleDesc, Motion, ObjectDesc, ObjectId};
#[cfg(feature = "tooling")]
pub use tooling::baselines::Method;
#[cfg(feature = "tooling")]
pub use tooling::camera::Camera;
#[cfg(feature = "tooling")]
pub use tooling::host::{Pass, PassTimings, Settings, SlicemapAo};
#[cfg(feature = "tooling")]
pub use tooling::scene::Scene;
