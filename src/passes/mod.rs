//! The slicemap's passes, one file each, with their shaders in `glsl/` under the same name.

pub mod ao;
pub mod repack;
pub mod slab;
pub mod upsample;
pub mod view_range;
pub mod voxelize;
pub mod voxelize_surface;
