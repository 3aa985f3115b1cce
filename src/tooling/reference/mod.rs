//! CPU references.

pub mod ao;
pub mod voxels;
