//! What both voxelizers share: the slab images' format and one object to voxelize, so that
//! the solid voxelizer (`voxelize.rs`) uses the surface voxelizer (`voxelize_surface.rs`)
//! without the surface voxelizer reading back from it.

use crate::desc::MeshRef;
use ash::vk;
use glam::DMat4;

/// Format of the slab images: 128 slices per texel (see `voxelize.rs` for the bit layout).
pub const SLAB_FORMAT: vk::Format = vk::Format::R32G32B32A32_UINT;

/// One object to voxelize.
#[derive(Debug, Clone, Copy)]
pub struct VoxelDraw {
    /// The object's triangles.
    pub mesh: MeshRef,
    /// Object space to (u, v, w) voxel coordinates, composed in f64.
    pub voxel_from_object: DMat4,
    /// Overlap layer: objects of one layer have pairwise disjoint boxes. Surfaces are 0.
    pub layer: u32,
    /// Voxelized as a surface (OR of the voxels the triangles meet, see
    /// `voxelize_surface.rs`) instead of a solid (XOR fill).
    pub surface: bool,
    /// With `surface`: a closed solid thinner than a voxel, of this thickness (object
    /// units, signed as in
    /// `Voxelization::ThinSolid`), drawn as
    /// its thickened mid-surface rather than as its faces.
    pub thin_solid_thickness: Option<f64>,
}
