//! `AoPass`: volumetric AO per pixel from a depth and a normal image and the repacked slicemap
//! (see `glsl/ao.frag` for the estimator and the brick layout's loop, `glsl/ao_bytes.frag` for
//! the bytes layout's). Output: R8_UNORM or R16_UNORM, 1 = unoccluded; at half resolution an
//! R32G32B32A32_SFLOAT image of (AO, shaded point in voxels) for [`super::upsample`].
//!
//! The loop's bounds are specialization constants computed from R in voxels
//! ([`LoopShape`]); a pixel's data never sets them, and a pixel whose sphere centre is not
//! finite (a NaN or zero normal, a depth that unprojects to infinity, a wrong `reversed_z`)
//! writes 1.
//!
//! An instrumented variant (a specialization constant) counts the slicemap loads per pixel
//! into a host-visible buffer ([`AoPass::load_count`]).
//!
//! Optional outputs: the bent normal (a second colour attachment, written by a shader module
//! of its own so that passes without it run the module they ran before; brick layouts at full
//! resolution only), and the multi-bounce fit applied to the AO (`glsl/include/slicemap_ao_multi_bounce.glsl`).

use crate::desc::{AoInputs, Estimator, NormalEncoding, NormalSpace, SlicemapLayout, MAX_LEVELS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::{
    begin_rendering, cleared_attachment, specialization_constants, Descriptor, GraphicsDesc,
    Pipeline, PipelineSet, PushDescriptorLayout, Specialization,
};
use crate::vk::resources::Buffer;
use crate::vk::Context;
use ash::vk;
use glam::DMat3;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Output formats the AO pass writes.
pub const AO_FORMATS: [vk::Format; 2] = [vk::Format::R8_UNORM, vk::Format::R16_UNORM];

/// Formats of the optional bent-normal output: RGBA16F and RGBA32F hold the unit world-space
/// vector in xyz (w = 0; 0 everywhere for pixels that see no geometry), RG16F its octahedral
/// encoding (Cigolle et al. 2014, signed, as [`NormalEncoding::Octahedral`] reads it).
pub const BENT_NORMAL_FORMATS: [vk::Format; 3] = [
    vk::Format::R16G16B16A16_SFLOAT,
    vk::Format::R32G32B32A32_SFLOAT,
    vk::Format::R16G16_SFLOAT,
];

/// The shader's encoding constant for a bent-normal format: 2 (octahedral) for two channels.
fn bent_encoding(format: vk::Format) -> u32 {
    if format == vk::Format::R16G16_SFLOAT {
        2
    } else {
        0
    }
}

/// Checks a multi-bounce albedo: finite, in [0, 1].
///
/// # Errors
/// [`Error::InvalidArgument`] otherwise.
pub fn check_albedo(albedo: f32) -> Result<()> {
    if !(0.0..=1.0).contains(&albedo) {
        return Err(Error::InvalidArgument(format!(
            "the multi-bounce albedo must be in [0, 1], got {albedo}"
        )));
    }
    Ok(())
}

/// The multi-bounce fit of Jimenez et al. 2016 (the GTAO paper) for AO `x` and albedo `albedo`,
/// as `glsl/include/slicemap_ao_multi_bounce.glsl` computes it (in f32): what the GPU applies, for checks.
pub fn multi_bounce(x: f32, albedo: f32) -> f32 {
    let a = 2.0404 * albedo - 0.3324;
    let b = -4.7951 * albedo + 0.6417;
    let c = 2.7552 * albedo + 0.6903;
    x.max(((x * a + b) * x + c) * x)
}

/// Format of the AO pass's samples when a compute pass writes the output from them (half
/// resolution, and the cosine estimator's interleaved directions): (AO, the shaded sample's
/// tangent plane n . p and octahedral n, in voxels).
pub const SAMPLE_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// Lift of the tangent sphere's centre beyond R, in voxels, on a single grid and cascade
/// level 0: half a voxel keeps the voxels a solid's centre rule fills below the shaded surface
/// out of the sphere; 1/256 more absorbs depth reconstruction error.
pub const SURFACE_OFFSET_VOXELS: f32 = 0.5 + 1.0 / 256.0;

/// The same lift on cascade levels 1 and up, in their voxels: a whole voxel. There the
/// voxelizer draws solids thinner than the level's voxel (a sidewalk, a kerb, rubble) as their
/// jittered mid-surface, whose set voxels reach up to a whole voxel past the face
/// (`Voxelization::ThinSolid`), as a surface's do; half a voxel lets the shaded surface's own
/// voxels into the sphere. Level 0 keeps half a voxel: its creases are the ones resolved, and
/// a whole voxel there loses them (docs/cascades.md).
pub const COARSE_LEVEL_OFFSET_VOXELS: f32 = 1.0 + 1.0 / 256.0;

/// The sphere's lift at cascade level `level` (0 for a single grid), in that level's voxels.
pub fn sphere_lift_voxels(level: u32) -> f32 {
    if level == 0 {
        SURFACE_OFFSET_VOXELS
    } else {
        COARSE_LEVEL_OFFSET_VOXELS
    }
}

/// The push block of the AO and upsample passes: how to get a pixel's point and normal in
/// voxel coordinates from the host's depth and normal images.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct SurfacePush {
    voxel_from_ndc: [f32; 16],
    grid_from_normal: [[f32; 4]; 3],
    far_depth: f32,
}

impl SurfacePush {
    /// The block for `inputs` over `grid` (whose layouts the module checked before recording
    /// anything, [`AoInputs::check_layouts`]).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the view-projection matrix is not invertible.
    pub(crate) fn new(grid: &SliceGrid, inputs: &AoInputs) -> Result<Self> {
        let world_from_ndc = inputs.world_from_ndc()?;
        let permutation = DMat3::from_mat4(grid.voxel_from_world()) * grid.voxel;
        let grid_from_normal = match inputs.normal_space {
            NormalSpace::World => permutation,
            NormalSpace::View => permutation * DMat3::from_mat4(inputs.view).inverse(),
        };
        let g = grid_from_normal.as_mat3();
        let col = |c: glam::Vec3| [c.x, c.y, c.z, 0.0];
        Ok(Self {
            voxel_from_ndc: (grid.voxel_from_world() * world_from_ndc)
                .as_mat4()
                .to_cols_array(),
            grid_from_normal: [col(g.x_axis), col(g.y_axis), col(g.z_axis)],
            far_depth: inputs.far_depth(),
        })
    }
}

specialization_constants! {
    /// `glsl/ao.frag`'s and `glsl/ao_bytes.frag`'s specialization constants, by the
    /// `constant_id` each shader declares.
    struct AoConstants {
        /// The normal image's encoding ([`NormalEncoding::constant`]).
        encoding: u32 = 0,
        /// R in voxels.
        radius: f32 = 1,
        /// The sphere's lift at the draw's level ([`sphere_lift_voxels`]).
        offset: f32 = 2,
        brick_x: i32 = 3,
        brick_y: i32 = 4,
        window_bits: i32 = 5,
        window_stride: i32 = 6,
        /// [`LoopShape`]'s fields.
        windows: i32 = 7,
        bricks_u: i32 = 8,
        bricks_v: i32 = 9,
        reach: i32 = 10,
        /// The cosine estimator's directions a pixel (0: the sphere).
        directions: i32 = 11,
        /// Output pixels per AO pixel along each axis.
        scale: i32 = 12,
        bent_encoding: u32 = 13,
        depth_axis: u32 = 14,
        /// The multi-bounce albedo, negative for none.
        albedo: f32 = 15,
        /// This pipeline's cascade level, -1 without cascades.
        cascade_level: i32 = 16,
        cascade_levels: i32 = 17,
        /// Samples a direction of the cosine march.
        steps: i32 = 18,
        writes_samples: i32 = 19,
        direction_phases: i32 = 20,
    }
}

/// The column loop's bounds for R in voxels, as `glsl/ao.frag` takes them (specialization
/// constants).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopShape {
    /// Columns per axis around floor(c) that can lie within R: ceil(R + 0.5) - 1.
    pub reach: i32,
    /// Bricks along u and v that those columns can touch.
    pub bricks: (i32, i32),
    /// Window layers a pixel reads per brick: ceil((stride + 2R) / bits).
    pub windows: i32,
}

impl LoopShape {
    /// The shape for a tangent sphere of `radius` voxels over `layout`'s storage (the bytes
    /// layout's own loop, in `glsl/ao_bytes.frag`, does not use it).
    pub fn new(radius: f32, layout: SlicemapLayout) -> Self {
        let b = layout.shape();
        let reach = (radius as f64 + 0.5).ceil() as i32 - 1;
        let bricks_along = |n: u32| (n as i32 - 1 + 2 * reach) / n as i32 + 1;
        let windows = ((b.stride as f64 + 2.0 * radius as f64) / b.bits as f64).ceil() as i32;
        Self {
            reach,
            bricks: (bricks_along(b.x), bricks_along(b.y)),
            windows: windows.max(1),
        }
    }
}

/// The slicemap texel loads that `glsl/ao.frag` makes for a sphere of `radius` voxels centred
/// at `c` (in voxels), on a grid of `columns` (u, v) and `slices` under `layout`: the analytic
/// count the instrumented shader is checked against. Bricks: per brick with a column centre
/// within R, inside the grid, one load per window layer that exists and starts at or below the
/// sphere's top. Bytes: per column within R inside the storage (the raster padded to 16
/// columns), one load per byte its chord's slices touch.
pub fn analytic_loads(
    c: [f32; 3],
    radius: f32,
    layout: SlicemapLayout,
    columns: (u32, u32),
    slices: u32,
) -> u32 {
    let r = radius;
    if c.iter().any(|v| !v.is_finite()) {
        return 0;
    }
    let Some(b) = layout.brick() else {
        // The bytes shader treats the storage's padding columns (to 16) as part of the grid.
        let columns = (columns.0.div_ceil(16) * 16, columns.1);
        let mut loads = 0;
        let (i0, i1) = ((c[0] - r).floor() as i64, (c[0] + r).floor() as i64);
        let (j0, j1) = ((c[1] - r).floor() as i64, (c[1] + r).floor() as i64);
        for i in i0..=i1 {
            for j in j0..=j1 {
                let (du, dv) = (i as f32 + 0.5 - c[0], j as f32 + 0.5 - c[1]);
                let d2 = du * du + dv * dv;
                if d2 >= r * r || i < 0 || j < 0 || i >= columns.0 as i64 || j >= columns.1 as i64 {
                    continue;
                }
                let h = (r * r - d2).sqrt();
                let a = ((c[2] - h).floor() as i64).max(0);
                let top = ((c[2] + h).floor() as i64).min(slices as i64 - 1);
                if a <= top {
                    loads += (top >> 3) - (a >> 3) + 1;
                }
            }
        }
        return loads as u32;
    };
    let shape = LoopShape::new(r, layout);
    let (bw, bh) = (
        columns.0.div_ceil(b.x) as i64,
        columns.1.div_ceil(b.y) as i64,
    );
    let layers = slices.div_ceil(b.stride) as i64;
    let top = (columns.0 as f32, columns.1 as f32);
    let outside = c[0] + r < 0.0
        || c[1] + r < 0.0
        || c[0] - r > top.0
        || c[1] - r > top.1
        || c[2] + r < 0.0
        || c[2] - r > (layers as u32 * b.stride + b.bits) as f32;
    if outside {
        return 0;
    }
    let layer0 = ((c[2] - r) / b.stride as f32).floor() as i64;
    let cw = c[2] - (layer0 * b.stride as i64) as f32;
    let cell = (c[0].floor() as i64, c[1].floor() as i64);
    let first_brick = (
        (cell.0 - shape.reach as i64).div_euclid(b.x as i64),
        (cell.1 - shape.reach as i64).div_euclid(b.y as i64),
    );
    let mut loads = 0;
    for by in 0..shape.bricks.1 as i64 {
        for bx in 0..shape.bricks.0 as i64 {
            let brick = (first_brick.0 + bx, first_brick.1 + by);
            let first = (brick.0 * b.x as i64, brick.1 * b.y as i64);
            let nearest = |cell: i64, first: i64, n: u32| {
                (cell as f32 + 0.5).clamp(first as f32 + 0.5, (first + n as i64) as f32 - 0.5)
            };
            let dn = (
                nearest(cell.0, first.0, b.x) - c[0],
                nearest(cell.1, first.1, b.y) - c[1],
            );
            if dn.0 * dn.0 + dn.1 * dn.1 >= r * r {
                continue;
            }
            if brick.0 < 0 || brick.1 < 0 || brick.0 >= bw || brick.1 >= bh {
                continue;
            }
            for m in 0..shape.windows as i64 {
                let layer = layer0 + m * (b.bits / b.stride) as i64;
                if (m * b.bits as i64) as f32 <= cw + r && (0..layers).contains(&layer) {
                    loads += 1;
                }
            }
        }
    }
    loads
}

/// What the instrumented AO frame counted ([`AoModule::load_count`](crate::AoModule::load_count)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoadCount {
    /// Slicemap texel loads over the frame.
    pub loads: u64,
    /// Pixels that sampled the slicemap (saw geometry, had a finite sphere centre).
    pub pixels: u64,
}

impl LoadCount {
    /// Mean loads per sampled pixel (0 with none).
    pub fn per_pixel(&self) -> f64 {
        if self.pixels == 0 {
            0.0
        } else {
            self.loads as f64 / self.pixels as f64
        }
    }
}

/// What an AO pass is built for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AoPassDesc {
    /// Size of the host's depth and normal images, in pixels.
    pub extent: vk::Extent2D,
    /// Format of the full-resolution output: one of [`AO_FORMATS`].
    pub format: vk::Format,
    /// Frame slots the pass is recorded for (at least one; a slot out of range is an error).
    pub slots: usize,
    /// R in voxels.
    pub voxels_per_radius: f32,
    /// The slicemap's layout.
    pub layout: SlicemapLayout,
    /// 1: full resolution; 2: half width and height into [`SAMPLE_FORMAT`] (bricks only).
    pub scale: u32,
    /// Room in the load counter for the instrumented variant's per-pixel record; without it
    /// the counter is 16 bytes and [`AoPass::record_counting_loads`] is an error.
    pub count_loads: bool,
    /// Also write the bent normal, in this format (one of [`BENT_NORMAL_FORMATS`]): brick
    /// layouts, full resolution, not with `count_loads`.
    pub bent_normal_format: Option<vk::Format>,
    /// The world axis of the grid's w (the bent normals' mapping to world space).
    pub depth_axis: usize,
    /// Apply the multi-bounce fit with this albedo (in [0, 1]) to the AO.
    pub albedo: Option<f32>,
    /// What the pass estimates.
    pub estimator: Estimator,
    /// Camera-centred cascade levels the pass blends ([`AoPass::record_cascade`]); 0 for a
    /// single grid. `voxels_per_radius` is level 0's, halved at each level.
    pub cascade_levels: u32,
}

impl AoPassDesc {
    /// Whether the pass writes samples ([`SAMPLE_FORMAT`]) that a compute pass turns into the
    /// output ([`crate::passes::upsample`]): at half resolution, and for the cosine
    /// estimator, whose neighbouring pixels march interleaved subsets of its directions
    /// ([`Self::direction_phases`]) that the resolve averages.
    pub fn writes_samples(&self) -> bool {
        self.scale == 2 || self.direction_phases() > 1
    }

    /// How many interleaved subsets of the cosine estimator's directions a block of pixels (of
    /// the pass's output) marches, one a pixel (N directions each, phases x N in all): 16 over
    /// 4x4 blocks at full resolution, 4 over 2x2 blocks at half resolution; 1 for the sphere.
    pub fn direction_phases(&self) -> u32 {
        match self.estimator {
            Estimator::Cosine { .. } if self.scale == 1 => 16,
            Estimator::Cosine { .. } => 4,
            Estimator::Sphere => 1,
        }
    }
}

/// One cascade level as the AO pass reads it: its window (in voxel coordinates before the
/// toroidal wrap), its repacked slicemap and where the window's first column is stored.
#[derive(Debug, Clone, Copy)]
pub struct CascadeLevelView {
    /// The level's window (see [`crate::cascade::Cascade::window`]).
    pub grid: SliceGrid,
    /// The level's repacked slicemap (toroidal storage).
    pub slicemap: vk::BufferView,
    /// Storage column of the window's first column, along u and v (multiples of the brick).
    pub storage_offset: [u32; 2],
    /// The window's sides past the scene's bounds (see
    /// [`crate::cascade::Cascade::open_sides`]): no border there.
    pub open_sides: u32,
}

/// One level of the cascade block (`glsl/ao.frag`): p_j = p_0 * s + t from level 0's window
/// voxels; the window's size and the blend band, in its voxels; its first brick in storage,
/// its open sides and the sphere's lift there ([`sphere_lift_voxels`], in 1/256 voxel).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct CascadeLevelBlock {
    pub(crate) from_level0: [f32; 4],
    pub(crate) extent_band: [f32; 4],
    pub(crate) wrap: [i32; 4],
}

impl CascadeLevelBlock {
    /// Level `index`'s block, `level`, level 0's window being `level0`, with a blend band of
    /// `band` voxels, over `layout`'s storage.
    pub(crate) fn new(
        level0: &SliceGrid,
        index: u32,
        level: &CascadeLevelView,
        band: f32,
        layout: SlicemapLayout,
    ) -> Self {
        let (g, storage) = (&level.grid, layout.shape());
        let s = level0.voxel / g.voxel;
        let t = g.permute(level0.origin - g.origin) / g.voxel;
        let [u, v, w] = g.axes();
        Self {
            from_level0: [t.x as f32, t.y as f32, t.z as f32, s as f32],
            extent_band: [g.dims[u] as f32, g.dims[v] as f32, g.dims[w] as f32, band],
            wrap: [
                (level.storage_offset[0] / storage.x) as i32,
                (level.storage_offset[1] / storage.y) as i32,
                level.open_sides as i32,
                (sphere_lift_voxels(index) * 256.0) as i32,
            ],
        }
    }
}

/// The AO pass's push block: the surface reconstruction, then the slicemap's size in texels
/// (along u, v) and layers.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct AoPush {
    surface: SurfacePush,
    extent: [i32; 3],
}

/// The AO pass: one full-screen triangle per frame writing the AO of each pixel (see the
/// [module docs](self)). Its descriptors are pushed with each draw (nothing cached by handle:
/// a host may hand in new views with old handle values); it keeps the load counter.
pub struct AoPass {
    ctx: Arc<Context>,
    desc: AoPassDesc,
    /// One pipeline per (normal encoding, instrumented, cascade level), all created by
    /// [`Self::prepare`]; shared with the pass of another size ([`Self::resized`]).
    pipelines: Arc<PipelineSet<(NormalEncoding, bool, u32)>>,
    /// Depth, normal, slicemap, load counter, cascade block.
    descriptors: Arc<PushDescriptorLayout>,
    /// Totals and per-pixel records of the instrumented variant (host-visible).
    counter: Buffer,
    counter_access: Access,
    /// Per slot, with cascades: the levels' block, written when recorded (host-visible).
    cascade_blocks: Vec<Buffer>,
}

impl AoPass {
    /// Creates the pass and every pipeline it can use, through the host's pipeline `cache`
    /// (`vk::PipelineCache::null()` for none).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `format` is not one of [`AO_FORMATS`], the scale is not 1
    /// or 2, or half resolution is asked of the bytes layout; [`Error::Vulkan`] or
    /// [`Error::Memory`] when creating an object fails.
    pub fn new(ctx: &Arc<Context>, desc: &AoPassDesc, cache: vk::PipelineCache) -> Result<Self> {
        Self::build(ctx, desc, cache, None)
    }

    /// The pass for another output size, sharing this one's pipelines (they do not depend on
    /// the size: viewport and scissor are dynamic); its own load counter and cascade blocks.
    ///
    /// # Errors
    /// As [`Self::new`], for the buffers.
    pub fn resized(&self, extent: vk::Extent2D) -> Result<Self> {
        let desc = AoPassDesc {
            extent,
            ..self.desc
        };
        let shared = (self.pipelines.clone(), self.descriptors.clone());
        Self::build(&self.ctx, &desc, vk::PipelineCache::null(), Some(shared))
    }

    #[allow(clippy::type_complexity)]
    fn build(
        ctx: &Arc<Context>,
        desc: &AoPassDesc,
        cache: vk::PipelineCache,
        shared: Option<(
            Arc<PipelineSet<(NormalEncoding, bool, u32)>>,
            Arc<PushDescriptorLayout>,
        )>,
    ) -> Result<Self> {
        if !AO_FORMATS.contains(&desc.format) {
            return Err(Error::InvalidArgument(format!(
                "AO output format {:?} is not one of {AO_FORMATS:?}",
                desc.format
            )));
        }
        if !(desc.scale == 1 || desc.scale == 2 && desc.layout.brick().is_some()) {
            return Err(Error::InvalidArgument(format!(
                "AO scale 1/{} with the {} layout: the AO pass runs at full resolution, or at half with a brick layout",
                desc.scale,
                desc.layout.name()
            )));
        }
        Self::check_options(desc)?;
        if desc.cascade_levels > 0 {
            // The levels are summed by blending into the target.
            let format = if desc.writes_samples() {
                SAMPLE_FORMAT
            } else {
                desc.format
            };
            for format in std::iter::once(format).chain(desc.bent_normal_format) {
                let blend = vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND;
                if !ctx.optimal_format_features(format).contains(blend) {
                    return Err(Error::Unsupported(format!(
                        "cascaded AO blends its levels into {format:?}, which this device cannot blend"
                    )));
                }
            }
        }
        let slots = desc.slots.max(1);
        let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
        let prepared = shared.is_some();
        let (pipelines, descriptors) = match shared {
            Some(shared) => shared,
            None => (
                Arc::new(PipelineSet::default()),
                Arc::new(PushDescriptorLayout::new(
                    ctx,
                    "ao",
                    vk::ShaderStageFlags::FRAGMENT,
                    &[
                        sampled,
                        sampled,
                        vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
                        vk::DescriptorType::STORAGE_BUFFER,
                        vk::DescriptorType::STORAGE_BUFFER,
                    ],
                )?),
            ),
        };
        let (w, h) = Self::output_size(desc);
        let counter_size = 16
            + if desc.count_loads {
                16 * w as u64 * h as u64
            } else {
                0
            };
        let counter = Buffer::new(
            ctx,
            "ao load counter",
            counter_size,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let mut cascade_blocks = Vec::new();
        if desc.cascade_levels > 0 {
            for slot in 0..slots {
                cascade_blocks.push(Buffer::new(
                    ctx,
                    &format!("ao cascade levels slot {slot}"),
                    (std::mem::size_of::<CascadeLevelBlock>() * MAX_LEVELS as usize) as u64,
                    vk::BufferUsageFlags::STORAGE_BUFFER,
                    MemoryLocation::CpuToGpu,
                )?);
            }
        }
        let mut this = Self {
            ctx: ctx.clone(),
            desc: AoPassDesc { slots, ..*desc },
            pipelines,
            descriptors,
            counter,
            counter_access: Access::Nothing,
            cascade_blocks,
        };
        if !prepared {
            this.prepare(cache)?;
        }
        Ok(this)
    }

    /// The pass's description.
    pub fn desc(&self) -> &AoPassDesc {
        &self.desc
    }

    /// The optional outputs' checks (bent normals, albedo).
    pub(crate) fn check_options(desc: &AoPassDesc) -> Result<()> {
        desc.estimator.check()?;
        if desc.estimator != Estimator::Sphere && desc.layout.brick().is_none() {
            return Err(Error::InvalidArgument(format!(
                "the cosine estimator reads brick layouts, not the {} layout",
                desc.layout.name()
            )));
        }
        if let Some(albedo) = desc.albedo {
            check_albedo(albedo)?;
        }
        if desc.cascade_levels > MAX_LEVELS {
            return Err(Error::InvalidArgument(format!(
                "at most {MAX_LEVELS} cascade levels, got {}",
                desc.cascade_levels
            )));
        }
        if desc.cascade_levels > 0 {
            let refused = if desc.layout.brick().is_none() {
                Some(format!(
                    "the {} layout: use a brick layout",
                    desc.layout.name()
                ))
            } else if desc
                .bent_normal_format
                .is_some_and(|f| bent_encoding(f) != 0)
            {
                Some("octahedral bent normals (blended levels need xyz)".to_string())
            } else {
                None
            };
            if let Some(why) = refused {
                return Err(Error::InvalidArgument(format!(
                    "cascaded slicemaps (a scene larger than one grid within the budget) do not support {why} yet"
                )));
            }
        }
        let Some(format) = desc.bent_normal_format else {
            return Ok(());
        };
        if !BENT_NORMAL_FORMATS.contains(&format) {
            return Err(Error::InvalidArgument(format!(
                "bent-normal format {format:?} is not one of {BENT_NORMAL_FORMATS:?}"
            )));
        }
        let refused = if desc.layout.brick().is_none() {
            Some(format!(
                "the {} layout (the reference path): use a brick layout",
                desc.layout.name()
            ))
        } else if desc.scale != 1 {
            Some("half resolution: bent normals need full resolution (AO scale 1)".into())
        } else if desc.count_loads {
            Some("the instrumented load-counting variant".into())
        } else if desc.depth_axis > 2 {
            Some(format!("depth axis {}", desc.depth_axis))
        } else {
            None
        };
        match refused {
            Some(why) => Err(Error::InvalidArgument(format!(
                "bent normals are not written with {why}"
            ))),
            None => Ok(()),
        }
    }

    /// Creates every pipeline the frame path can ask for (each normal encoding, and the
    /// instrumented variant with `count_loads`), through `cache` (null for none).
    fn prepare(&mut self, cache: vk::PipelineCache) -> Result<()> {
        for encoding in NormalEncoding::ALL {
            if self.desc.cascade_levels > 0 {
                for level in 0..self.desc.cascade_levels {
                    self.pipeline_for(encoding, false, level, cache)?;
                    if self.desc.count_loads {
                        self.pipeline_for(encoding, true, level, cache)?;
                    }
                }
                continue;
            }
            self.pipeline_for(encoding, false, 0, cache)?;
            if self.desc.count_loads {
                self.pipeline_for(encoding, true, 0, cache)?;
            }
        }
        Ok(())
    }

    /// The size the pass renders at: the host's images, or half of them rounded up.
    pub fn output_size(desc: &AoPassDesc) -> (u32, u32) {
        (
            desc.extent.width.div_ceil(desc.scale),
            desc.extent.height.div_ceil(desc.scale),
        )
    }

    fn pipeline_for(
        &mut self,
        encoding: NormalEncoding,
        count: bool,
        level: u32,
        cache: vk::PipelineCache,
    ) -> Result<&Pipeline> {
        let d = self.desc;
        let format = if d.writes_samples() {
            SAMPLE_FORMAT
        } else {
            d.format
        };
        let bent = d.bent_normal_format.filter(|_| !count);
        let formats: Vec<vk::Format> = std::iter::once(format).chain(bent).collect();
        let cascade = d.cascade_levels > 0;
        // Level l's voxels are 2^l times level 0's: R in its voxels halves at each level.
        let radius = d.voxels_per_radius / (1u32 << level) as f32;
        let shape = LoopShape::new(radius, d.layout);
        let (b, storage) = (d.layout.brick(), d.layout.shape());
        let constants = Specialization::of(&AoConstants {
            encoding: encoding.constant(),
            radius,
            offset: sphere_lift_voxels(level),
            brick_x: storage.x as i32,
            brick_y: storage.y as i32,
            window_bits: storage.bits as i32,
            window_stride: storage.stride as i32,
            windows: shape.windows,
            bricks_u: shape.bricks.0,
            bricks_v: shape.bricks.1,
            reach: shape.reach,
            directions: d.estimator.directions().unwrap_or(0) as i32,
            scale: d.scale as i32,
            bent_encoding: bent.map_or(0, bent_encoding),
            depth_axis: d.depth_axis as u32,
            albedo: d.albedo.unwrap_or(-1.0),
            cascade_level: if cascade { level as i32 } else { -1 },
            cascade_levels: d.cascade_levels as i32,
            steps: Estimator::cosine_steps(radius) as i32,
            writes_samples: d.writes_samples() as i32,
            direction_phases: d.direction_phases() as i32,
        });
        let (ctx, layout) = (&self.ctx, self.descriptors.layout());
        let cosine = d.estimator != Estimator::Sphere;
        let fragment = match (b, bent, cosine) {
            (Some(_), Some(_), false) => shaders::AO_FRAG_BENT_NORMALS,
            (Some(_), None, false) => shaders::AO_FRAG[count as usize],
            (Some(_), Some(_), true) => shaders::AO_FRAG_COSINE_BENT_NORMALS,
            (Some(_), None, true) if count => shaders::AO_FRAG_COSINE_COUNTING_LOADS,
            (Some(_), None, true) => shaders::AO_FRAG_COSINE,
            (None, _, _) => shaders::AO_BYTES_FRAG[count as usize],
        };
        let pipelines = Arc::get_mut(&mut self.pipelines).ok_or_else(|| {
            Error::InvalidArgument("AO pipelines are created before the pass is shared".into())
        })?;
        pipelines.get_or_create((encoding, count, level), || {
            Pipeline::graphics_specialized(
                ctx,
                &GraphicsDesc {
                    name: if count { "ao counting loads" } else { "ao" },
                    vertex: shaders::AO_VERT,
                    fragment,
                    color_formats: &formats,
                    additive_blend: cascade,
                    set_layouts: &[layout],
                    push_constant_size: std::mem::size_of::<AoPush>() as u32,
                    cache,
                    ..Default::default()
                },
                &constants,
            )
        })
    }

    /// Records the AO of one frame into `target`: a view of an image of the pass's output size
    /// ([`Self::output_size`]) and format (the module's, or [`SAMPLE_FORMAT`] when
    /// [`AoPassDesc::writes_samples`]).
    ///
    /// Expects the depth and normal images in the layouts `inputs` gives, their writes made
    /// visible to fragment-shader reads; the slicemap's writes visible to fragment-shader
    /// texel-buffer reads ([`crate::vk::barrier::Access::ShaderTexelRead`]), `slicemap`
    /// its texel view; `target` writable as a colour attachment (COLOR_ATTACHMENT_OPTIMAL).
    /// The descriptors are pushed into `cmd`: any number of records per slot and frame.
    /// `bent_target`: the bent-normal image (of [`AoPassDesc::bent_normal_format`], same size
    /// and state as `target`), given exactly when the pass was built with bent normals.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        slicemap: vk::BufferView,
        target: vk::ImageView,
        bent_target: Option<vk::ImageView>,
    ) -> Result<()> {
        let targets = self.targets(target, bent_target)?;
        self.record_variant(cmd, slot, grid, inputs, slicemap, &targets, false)
    }

    /// The colour attachments: the AO target, then the bent normals', given exactly when the
    /// pass writes them.
    fn targets(
        &self,
        target: vk::ImageView,
        bent_target: Option<vk::ImageView>,
    ) -> Result<Vec<vk::ImageView>> {
        if bent_target.is_some() != self.desc.bent_normal_format.is_some() {
            return Err(Error::InvalidArgument(
                "a bent-normal target is given exactly when the AO pass writes bent normals".into(),
            ));
        }
        Ok(std::iter::once(target).chain(bent_target).collect())
    }

    /// Like [`Self::record`] with the instrumented variant: the counter is cleared first and
    /// holds this frame's loads once it completes ([`Self::load_count`]). The pass must have
    /// been created with `count_loads`.
    #[allow(clippy::too_many_arguments)]
    pub fn record_counting_loads(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        slicemap: vk::BufferView,
        target: vk::ImageView,
    ) -> Result<()> {
        self.counting(cmd, |pass| {
            pass.record_variant(cmd, slot, grid, inputs, slicemap, &[target], true)
        })
    }

    /// Records `record` (an instrumented AO draw) between the counter's clear and the barrier
    /// that makes its counts available to the host.
    fn counting(
        &mut self,
        cmd: vk::CommandBuffer,
        record: impl FnOnce(&mut Self) -> Result<()>,
    ) -> Result<()> {
        if !self.desc.count_loads {
            return Err(Error::InvalidArgument(
                "counting loads needs a module created with count_loads".into(),
            ));
        }
        let ctx = self.ctx.clone();
        let d = &ctx.device;
        let c = self.counter.handle();
        barrier::record(
            d,
            cmd,
            &[],
            // Earlier uses of the counter (a previous count, the host's read) are done before
            // the clear.
            &[barrier::buffer(
                c,
                self.counter_access,
                Access::TransferWrite,
            )],
        );
        unsafe { d.cmd_fill_buffer(cmd, c, 0, vk::WHOLE_SIZE, 0) };
        barrier::record(
            d,
            cmd,
            &[],
            // The clear lands before the shader's atomics and writes.
            &[barrier::buffer(
                c,
                Access::TransferWrite,
                Access::FragmentStorageReadWrite,
            )],
        );
        record(self)?;
        barrier::record(
            d,
            cmd,
            &[],
            // The counts are made available to the host's read after the submission.
            &[barrier::buffer(
                c,
                Access::FragmentStorageReadWrite,
                Access::HostRead,
            )],
        );
        self.counter_access = Access::HostRead;
        Ok(())
    }

    /// The loads the last instrumented frame counted; read once that frame has completed.
    ///
    /// # Errors
    /// [`Error::Memory`] if the counter cannot be read.
    pub fn load_count(&self) -> Result<LoadCount> {
        let bytes = self.counter.mapped()?;
        let word =
            |i: usize| u32::from_ne_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        Ok(LoadCount {
            loads: word(0) as u64,
            pixels: word(4) as u64,
        })
    }

    /// The last instrumented frame's record per output pixel (rows top first): the sphere's
    /// centre in voxels and 1 + its loads, or zeros for a pixel that sampled nothing. For
    /// checks against [`analytic_loads`].
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] without `count_loads`; [`Error::Memory`] if it cannot be read.
    pub fn load_records(&self) -> Result<Vec<[f32; 4]>> {
        if !self.desc.count_loads {
            return Err(Error::InvalidArgument(
                "per-pixel load records need a module created with count_loads".into(),
            ));
        }
        Ok(self.counter.mapped()?[16..]
            .chunks_exact(16)
            .map(|c| {
                let f = |i: usize| f32::from_ne_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                [f(0), f(4), f(8), f(12)]
            })
            .collect())
    }

    #[allow(clippy::too_many_arguments)]
    fn record_variant(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        slicemap: vk::BufferView,
        targets: &[vk::ImageView],
        count: bool,
    ) -> Result<()> {
        if slot >= self.desc.slots {
            return Err(Error::InvalidArgument(format!(
                "frame slot {slot} out of range"
            )));
        }
        // Binding 4 is not read without cascades: any storage buffer.
        let descriptors = self.descriptors(inputs, slicemap, self.counter.handle());
        let push = self.push_block(grid, inputs)?;
        let (w, h) = Self::output_size(&self.desc);
        let extent = vk::Extent2D {
            width: w,
            height: h,
        };
        let pipeline = self.pipeline(inputs, count, 0)?;
        pipeline.draw_fullscreen_with(cmd, targets, extent, &[], &descriptors, &push);
        Ok(())
    }

    /// The pipeline prepared for `inputs`' normal encoding, the instrumented variant or not, and
    /// cascade level `level` (0 for a single grid).
    fn pipeline(&self, inputs: &AoInputs, count: bool, level: u32) -> Result<&Pipeline> {
        self.pipelines
            .get((inputs.normal_encoding, count, level))
            .ok_or_else(|| Error::InvalidArgument("AO pipeline not prepared".into()))
    }

    /// The push block for a draw over `grid` (a single grid or a cascade level's window).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the view-projection matrix is not invertible.
    fn push_block(&self, grid: &SliceGrid, inputs: &AoInputs) -> Result<AoPush> {
        let (u, v, layers) = self.desc.layout.extent(grid);
        Ok(AoPush {
            surface: SurfacePush::new(grid, inputs)?,
            extent: [u as i32, v as i32, layers as i32],
        })
    }

    /// Depth, normal, `slicemap`, the load counter and the cascade block `cascade`.
    fn descriptors(
        &self,
        inputs: &AoInputs,
        slicemap: vk::BufferView,
        cascade: vk::Buffer,
    ) -> [Descriptor; 5] {
        [
            Descriptor::SampledImage(inputs.depth, inputs.depth_layout),
            Descriptor::SampledImage(inputs.normal, inputs.normal_layout),
            Descriptor::UniformTexelBuffer(slicemap),
            Descriptor::StorageBuffer(self.counter.handle()),
            Descriptor::StorageBuffer(cascade),
        ]
    }

    /// Records the AO of one frame from cascade `levels` (finest first) into `target`: one
    /// rendering, the target cleared to 0, then one full-screen draw per level adding its
    /// AO weighted by its share of each pixel, and the share no level holds as 1 (see
    /// `glsl/ao.frag`, "Cascades"). `band`: voxels (of each level) over which a level hands
    /// over to the next. Expects what [`Self::record`] expects, for every level's slicemap.
    #[allow(clippy::too_many_arguments)]
    pub fn record_cascade(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        levels: &[CascadeLevelView],
        band: f32,
        inputs: &AoInputs,
        target: vk::ImageView,
        bent_target: Option<vk::ImageView>,
    ) -> Result<()> {
        let targets = self.targets(target, bent_target)?;
        self.record_cascade_variant(cmd, slot, levels, band, inputs, &targets, false)
    }

    /// Like [`Self::record_cascade`] with the instrumented variant: the counter holds the
    /// loads of every level and the pixels sampled (no per-pixel records) once it completes.
    #[allow(clippy::too_many_arguments)]
    pub fn record_cascade_counting_loads(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        levels: &[CascadeLevelView],
        band: f32,
        inputs: &AoInputs,
        target: vk::ImageView,
    ) -> Result<()> {
        self.counting(cmd, |pass| {
            pass.record_cascade_variant(cmd, slot, levels, band, inputs, &[target], true)
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn record_cascade_variant(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        levels: &[CascadeLevelView],
        band: f32,
        inputs: &AoInputs,
        targets: &[vk::ImageView],
        count: bool,
    ) -> Result<()> {
        if slot >= self.desc.slots || levels.len() != self.desc.cascade_levels as usize {
            return Err(Error::InvalidArgument(format!(
                "cascade AO of slot {slot} with {} levels: the pass has {} slots and {} levels",
                levels.len(),
                self.desc.slots,
                self.desc.cascade_levels
            )));
        }
        let blocks: Vec<CascadeLevelBlock> = levels
            .iter()
            .zip(0..)
            .map(|(l, i)| CascadeLevelBlock::new(&levels[0].grid, i, l, band, self.desc.layout))
            .collect();
        // The slot's previous frame has completed (the module's begin_frame contract): the
        // block is free to write; every record of a frame writes the same levels. The submit
        // makes host writes to coherent memory visible.
        let bytes: &[u8] = bytemuck::cast_slice(&blocks);
        let block = &mut self.cascade_blocks[slot];
        block.mapped_mut()?[..bytes.len()].copy_from_slice(bytes);
        let block = block.handle();
        // Everything that can fail, before the rendering begins.
        let draws = levels
            .iter()
            .enumerate()
            .map(|(l, level)| {
                Ok((
                    self.pipeline(inputs, count, l as u32)?,
                    self.push_block(&level.grid, inputs)?,
                    self.descriptors(inputs, level.slicemap, block),
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        let d = &self.ctx.device;
        let (width, height) = Self::output_size(&self.desc);
        let extent = vk::Extent2D { width, height };
        // Cleared to 0: the levels' shares are added to it.
        let color: Vec<_> = targets.iter().map(|&v| cleared_attachment(v)).collect();
        begin_rendering(d, cmd, extent, &color, None);
        for (pipeline, push, descriptors) in &draws {
            pipeline.bind(cmd, &[]);
            pipeline.push_descriptors(cmd, descriptors);
            pipeline.push(cmd, push);
            unsafe { d.cmd_draw(cmd, 3, 1, 0, 0) };
        }
        unsafe { d.cmd_end_rendering(cmd) };
        Ok(())
    }
}
