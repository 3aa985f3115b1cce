//! What a host describes: the module (grid, image, frames in flight, estimator, slicemap
//! layout and budget), its objects and their meshes, and each frame's inputs. Plain values,
//! checked where the module takes them; the passes and the module depend on them, never the
//! other way round.

mod cascade;
mod estimator;
mod inputs;
mod layout;
mod mesh;

pub use cascade::{CascadeDesc, MAX_LEVELS};
pub use estimator::Estimator;
pub use inputs::{
    AoInputs, AoTarget, NormalEncoding, NormalSpace, DEPTH_INPUT_LAYOUTS, NORMAL_INPUT_LAYOUTS,
};
pub use layout::{BrickShape, SlicemapLayout};
pub(crate) use mesh::position_bytes;
pub use mesh::{IndexRef, MeshRef, POSITION_FORMATS};

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::grid::LatticePlanes;
use ash::vk;
use glam::DMat4;

/// The AO pass's resolution against the output's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AoScale {
    /// The AO pass shades every output pixel.
    #[default]
    Full,
    /// The AO pass runs at half width and height over the nearest sample of each 2x2 block,
    /// and a depth- and normal-aware upsample writes the full-size output (brick layouts
    /// only).
    Half,
}

impl AoScale {
    /// Output pixels per AO pixel along each axis: 1 or 2.
    pub fn divisor(self) -> u32 {
        match self {
            AoScale::Full => 1,
            AoScale::Half => 2,
        }
    }

    /// The scale as a factor of the output size: 1 or 0.5.
    pub fn factor(self) -> f32 {
        1.0 / self.divisor() as f32
    }

    /// The scale for a factor of 1 or 0.5.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for any other factor.
    pub fn from_factor(factor: f32) -> Result<Self> {
        match factor {
            1.0 => Ok(AoScale::Full),
            0.5 => Ok(AoScale::Half),
            other => Err(Error::InvalidArgument(format!(
                "AO scale must be 1 or 0.5, got {other}"
            ))),
        }
    }
}

/// How to build the module.
#[derive(Debug, Clone, Copy)]
pub struct ModuleDesc {
    /// The world box the grid covers (padded by `radius` on every side). Geometry outside it
    /// is ignored, column by column.
    pub bounds: Aabb,
    /// Tangent-sphere radius R, world units.
    pub radius: f64,
    /// Voxels per R (the paper's choice: 4).
    pub voxels_per_radius: f64,
    /// Width of the AO image in pixels (and of the host's depth and normal images).
    pub width: u32,
    /// Height of the AO image in pixels (and of the host's depth and normal images).
    pub height: u32,
    /// Format of the AO image: one of [`AO_FORMATS`](crate::passes::ao::AO_FORMATS) (R8_UNORM or
    /// R16_UNORM).
    pub output_format: vk::Format,
    /// Number of frame slots (1 to 8): how many frames the host may have recorded or executing at
    /// once. Each slot has its own slabs, repacked slicemap, AO image and timestamp pool.
    pub frames_in_flight: usize,
    /// How the repacked slicemap stores its slices: [`SlicemapLayout::default`] (the fastest
    /// measured) unless a host measures another.
    pub layout: SlicemapLayout,
    /// The AO pass's resolution against the output's.
    pub ao_scale: AoScale,
    /// Keep room for the instrumented AO variant's per-pixel load records
    /// ([`AoModule::record_ao_counting_loads`](super::AoModule::record_ao_counting_loads)):
    /// 16 bytes a pixel of host-visible memory.
    pub count_loads: bool,
    /// Also write each pixel's bent normal (the unit world-space vector from the shaded point to
    /// the centroid of the tangent sphere's empty part) into a per-slot image of this format:
    /// one of [`BENT_NORMAL_FORMATS`](crate::passes::ao::BENT_NORMAL_FORMATS) (RGBA16F, RGBA32F
    /// xyz; RG16F octahedral); see [`AoModule::bent_normal_image`](super::AoModule::bent_normal_image).
    /// Brick layouts at `ao_scale` 1 only, not with `count_loads`. `None`: nothing is created
    /// and the AO pass runs the shader it runs without the option.
    pub bent_normal_format: Option<vk::Format>,
    /// Apply the multi-bounce fit of Jimenez et al. 2016 (the GTAO paper) for this albedo, in
    /// [0, 1], to the AO output: AO' = max(x, ((a x + b) x + c) x) with a, b, c linear in the
    /// albedo (see `glsl/include/slicemap_ao_multi_bounce.glsl`). 0 leaves the AO as it is (up to 1.3e-6), 1
    /// brightens it most; AO 0 and 1 stay 0 and 1. `None`: plain AO.
    pub albedo: Option<f32>,
    /// The slicemap's memory budget and level count: a single grid over `bounds` when it fits,
    /// camera-following cascade levels otherwise (see [`Cascade`](crate::Cascade)). Cascades write bent
    /// normals only in xyz formats (blended across bands: renormalize).
    pub cascade: CascadeDesc,
    /// What the AO pass estimates: the cosine-weighted visibility within 2R that ray-traced
    /// AO computes ([`Estimator::cosine`], the default: closer to ray-traced AO than GTAO by
    /// 3x to 9x), or the paper's tangent-sphere empty fraction ([`Estimator::Sphere`]: the
    /// bytes layout's only one, and about a third of the loads); see docs/cosine-estimator.md.
    pub estimator: Estimator,
    /// Per world axis, a coordinate the finest voxels put a face on (the floor's height, a main
    /// wall): faces there are voxelized exactly, and the creases along them shaded as they
    /// are; elsewhere faces may be off by up to half a voxel. [`LatticePlanes::heaviest`]
    /// finds the axis-aligned planes of most area in a scene's triangles. `NONE`: the grid is
    /// centred on `bounds`.
    pub lattice_planes: LatticePlanes,
}

/// Whether an object is cached in the static slabs or voxelized every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Voxelized once into the cached static slabs; voxelized again (with every other static
    /// object) only after a static object is added, moved or removed.
    Static,
    /// Voxelized every frame into the frame slot's slabs.
    Dynamic,
}

/// One object of the host's scene: a closed solid.
#[derive(Debug, Clone)]
pub struct ObjectDesc {
    /// For error messages.
    pub name: String,
    /// The mesh's triangles in the host's buffers, read in place each time the object is voxelized:
    /// the buffers must stay alive, unchanged in layout, while the object is in the module.
    pub mesh: MeshRef,
    /// Object to world, in f64.
    pub world_from_object: DMat4,
    /// The mesh's box in object space (for overlap detection).
    pub bounds: Aabb,
    /// Whether the object is cached in the static slabs or voxelized every frame.
    pub motion: Motion,
    /// Voxelize as a surface (the voxels its triangles meet, OR-ed) rather than as a closed
    /// solid (XOR fill): for open meshes, and solids thinner than a voxel. Surface meshes must
    /// have R32G32B32(A32)_SFLOAT positions, in a buffer that also has STORAGE_BUFFER usage (and
    /// an index buffer, if any, with STORAGE_BUFFER usage too; see
    /// docs/thin-solids.md).
    pub surface: bool,
    /// With `surface`: the object is a closed solid thinner than a voxel, of this thickness in
    /// object units (a plate's or a shell's wall, not 2 V / A, which counts the rim: the
    /// tooling's `Object::signed_thickness` estimates it; negative for a mesh wound clockwise
    /// seen from outside), voxelized as its thickened mid-surface rather than as its faces, so
    /// that it keeps its volume (see `voxelize_surface::voxelization`, which decides it, and
    /// `Voxelization::ThinSolid`). Needs a transform without shear or non-uniform scale.
    pub thin_solid_thickness: Option<f64>,
    /// For a closed solid (not `surface`): its signed thickness, as for
    /// `thin_solid_thickness`, when its mesh can also be drawn as a surface (what `surface`
    /// needs). Cascade levels whose voxel is larger than its thickness then voxelize it as its
    /// thickened mid-surface, as a single grid of that voxel would, instead of by parity, which
    /// drops it or makes it a whole voxel thick there (a kerb, a sidewalk, a fence seen from
    /// afar). `None`: `surface` and `thin_solid_thickness` decide at every level.
    pub mean_thickness: Option<f64>,
}

impl ModuleDesc {
    /// A module over `bounds` at tangent-sphere radius `radius` for images of `width` x
    /// `height`, with the defaults: 4 voxels per R, R8_UNORM output, 2 frames in flight, the
    /// default layout, full resolution, the cosine estimator, no load counting, bent normals
    /// or multi-bounce, the default cascade budget. Change fields afterwards as needed.
    pub fn new(bounds: Aabb, radius: f64, width: u32, height: u32) -> Self {
        Self {
            bounds,
            radius,
            voxels_per_radius: 4.0,
            width,
            height,
            output_format: vk::Format::R8_UNORM,
            frames_in_flight: 2,
            layout: SlicemapLayout::default(),
            ao_scale: AoScale::Full,
            count_loads: false,
            bent_normal_format: None,
            albedo: None,
            cascade: CascadeDesc::default(),
            estimator: Estimator::default(),
            lattice_planes: LatticePlanes::NONE,
        }
    }
}

impl ObjectDesc {
    /// A closed solid (`surface` false, no thin-solid thickness) named `name`, its `mesh` with
    /// object-space box `bounds`, placed by `world_from_object`.
    pub fn solid(
        name: impl Into<String>,
        mesh: MeshRef,
        bounds: Aabb,
        world_from_object: DMat4,
        motion: Motion,
    ) -> Self {
        Self {
            name: name.into(),
            mesh,
            world_from_object,
            bounds,
            motion,
            surface: false,
            thin_solid_thickness: None,
            mean_thickness: None,
        }
    }
}
