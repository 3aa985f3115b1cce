//! slicemap-ao: dynamic ambient occlusion from a solid slicemap (Cox and Kautz, "Dynamic
//! Ambient Occlusion from Volumetric Proxies"), in explicit Vulkan through ash.
//!
//! Three passes, each recorded into a command buffer the caller hands in:
//! [`voxelize::VoxelizePass`] (XOR raster into RGBA32UI slabs, OR-merged across overlap
//! layers), [`repack::RepackPass`] (slabs to an R8_UINT array) and [`ao::AoPass`] (the tangent
//! sphere's empty fraction per pixel, over a [`gbuffer::GBufferPass`]). [`SlicemapAo`] wires
//! them together with their barriers and timestamps.

pub mod ao;
pub mod camera;
pub mod cpu_ao;
pub mod error;
pub mod gbuffer;
pub mod geometry;
pub mod grid;
pub mod gtao;
pub mod reference;
pub mod renderer;
pub mod repack;
pub mod report;
pub mod scene;
pub mod screen_space;
pub mod ssao;
pub mod vk;
pub mod voxelize;

mod shaders {
    include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
}

pub use camera::Camera;
pub use error::{Error, Result};
pub use grid::SliceGrid;
pub use renderer::{Pass, PassTimings, Settings, SlicemapAo};
pub use scene::Scene;
pub use screen_space::Method;
