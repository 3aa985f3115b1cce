//! `SurfaceVoxelizer`: open (non-watertight) meshes voxelized as surfaces, and solids thinner
//! than a voxel as their thickened mid-surface ([`Voxelization::ThinSolid`]), OR-ed into the
//! slabs after the solids of overlap layer 0, inside the same rendering.
//!
//! An open mesh leaves unmatched crossings that XOR would turn into a flood of the rest of the
//! column. Instead each triangle sets the voxels it meets (see `glsl/voxelize_surface.frag` for
//! the rule, `reference::voxelize` for the CPU side). Why inside layer 0's rendering: colour
//! attachment logic ops happen in primitive order, so OR-ing after every XOR draw of the layer
//! cannot be undone by an XOR; later layers are OR-merged, and OR commutes. No extra barrier
//! or render pass.
//!
//! The vertex shader reads each triangle's corners from the mesh's vertex buffer bound as a
//! storage buffer: surface meshes have R32G32B32_SFLOAT or R32G32B32A32_SFLOAT positions at a
//! 4-byte-aligned offset and stride, in a buffer with STORAGE_BUFFER usage; indexed ones (16- or
//! 32-bit) read their indices from the index buffer bound as storage too (STORAGE_BUFFER usage).

use super::slab::{VoxelDraw, SLAB_FORMAT};
use crate::desc::{position_bytes, Estimator, MeshRef, MAX_LEVELS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{Descriptor, GraphicsDesc, Pipeline, PipelineSet, PushDescriptorLayout};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

/// How an object is voxelized on a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Voxelization {
    /// A closed solid: XOR fill, a voxel is set when its centre is inside.
    Solid,
    /// An open mesh: every voxel a triangle meets, OR-ed (an unmatched crossing would flood
    /// the rest of its column under XOR).
    Surface,
    /// A closed solid thinner than a voxel (a plate, a fin, a thin shell), drawn by the surface
    /// voxelizer as its mid-surface instead of by XOR fill: the faces `is_mid_surface_face`
    /// selects, moved by half the thickness into the solid. Such a face sets each voxel whose
    /// sample point lies less than half the thickness from the face's plane, the sample's foot
    /// on that plane inside the face. The sample point is the voxel's centre moved along the
    /// face normal's dominant axis by `sample_shift`, the same for every voxel on a line
    /// along that axis: the centre rule of solids (the paper's) with each line's centres
    /// jittered by a low-discrepancy lattice, by as much as the face needs. Where the face
    /// crosses its lines (the phase of the crossing within a voxel) changes from line to line by
    /// its two slopes; when q times both lie near whole numbers (`jitter`), the crossings
    /// take about q phases, 1/q apart, so a jitter over 1/q voxel fills the gaps (over a whole
    /// voxel for an axis-aligned face, q = 1), one lattice point per block of lines that holds
    /// each phase equally often. A face no q fits (q = 0) has phases spread by its slopes
    /// alone and keeps its centres. A line's expected count is then the solid's length along
    /// it at every position of the solid, so that no plate lying between two centres is lost
    /// whole nor one through a centre doubled; the set voxels stay within 1/(2q) voxel (up to
    /// 0.2 more for q > 1) and half the thickness of the solid, where a full jitter puts them
    /// up to half a voxel off; and as a solid moves, a line's voxels enter and leave in order,
    /// as under parity.
    ThinSolid {
        /// Thickness, object units: negative for a mesh wound clockwise seen from
        /// outside (the faces then move along their counter-clockwise normal, still inward).
        thickness: f64,
    },
}

/// How an object is voxelized on `grid`: open meshes as surfaces; closed ones as solids, or as
/// their thickened mid-surface when their thickness is under one voxel. `signed_thickness` is
/// the thickness (a plate's or a shell's wall), negative for a mesh wound clockwise seen from
/// outside.
///
/// Why (measured in docs/thin-solids.md): volumetric AO counts volume. The faces' voxels
/// make a plate a quarter of a voxel thick one or two voxels thick (too dark); parity keeps a
/// voxel only where its centre is inside, so an axis-aligned plate between two slice centres
/// vanishes whole (light leaks) and one around a centre becomes a full voxel. Jittering each
/// line of centres across the plate, by as much as the face's slopes need, keeps the volume at
/// every position of the plate and the set voxels within 1/(2q) voxel of it (q the face's
/// jitter divisor, up to 0.2 more for q > 1), spread by a low-discrepancy lattice.
///
/// Per object, by thickness: a mostly thick object (a box with a fin) keeps parity and loses
/// the fin where no voxel centre is inside it; a mostly thin one is all mid-surface, its thick
/// parts a shell of its thickness. Per-region decisions would need each triangle's
/// local thickness on the GPU: not done.
pub fn voxelization(open: bool, signed_thickness: f64, grid: &SliceGrid) -> Voxelization {
    if open {
        Voxelization::Surface
    } else if signed_thickness.abs() < grid.voxel {
        Voxelization::ThinSolid {
            thickness: signed_thickness,
        }
    } else {
        Voxelization::Solid
    }
}

/// The direction the mid-surface's faces lean towards: of the two faces of a thin plate (or
/// shell), the one whose counter-clockwise normal has a positive component along it. Its
/// components are rationally independent (1, sqrt 2, sqrt 3, normalized), so that no plate
/// with a simple normal (an axis, a diagonal) is edge-on to it and rounding cannot pick both
/// faces or neither. Must match `MID_SURFACE_LEAN` in `glsl/voxelize_surface.vert`, digit for
/// digit (hence the literal, not `FRAC_1_SQRT_2`).
#[allow(clippy::approx_constant)]
pub const MID_SURFACE_LEAN: [f64; 3] = [0.408_248_29, 0.577_350_27, 0.707_106_78];

/// Whether a face with counter-clockwise (unnormalized) normal `normal` belongs to the
/// mid-surface (see [`Voxelization::ThinSolid`]).
pub fn is_mid_surface_face(normal: [f64; 3]) -> bool {
    let d = MID_SURFACE_LEAN;
    normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2] > 0.0
}

/// Steps of the sample-offset lattice along the two axes across a line of voxels, in units of
/// 2^-32: the R2 sequence (powers of 1 / 1.3247..., the "plastic" constant), whose points
/// cover [0, 1) evenly over any region of the plane. Must match `glsl/voxelize_surface.frag`.
const SAMPLE_OFFSET_STEPS: [u32; 2] = [0xc13f_a9a9, 0x91e1_0da5];

/// The sample offset in [0, 1) of a line (or, see `sample_shift`, a block of lines) of voxels
/// along a thin solid's face's dominant axis (see [`Voxelization::ThinSolid`]) at indices (`a`,
/// `b`) on the two other axes, in their order (u before v before w), in steps of 2^-24 (exact in
/// f32, as on the GPU).
fn sample_offset(a: u32, b: u32) -> f64 {
    let h = a
        .wrapping_mul(SAMPLE_OFFSET_STEPS[0])
        .wrapping_add(b.wrapping_mul(SAMPLE_OFFSET_STEPS[1]));
    (h >> 8) as f64 / (1u32 << 24) as f64
}

/// The jitter divisors a thin solid's face may take, 1 to this (see `jitter`). Must match
/// `glsl/voxelize_surface.frag`.
pub const JITTER_DENOMINATORS: u32 = 6;

/// How close to whole numbers (in voxels) q times a face's slopes must lie for q to be its
/// jitter divisor. Must match `glsl/voxelize_surface.frag`.
pub const JITTER_TOLERANCE: f64 = 0.2;

/// How a thin solid's face jitters its lines' sample points (see [`Voxelization::ThinSolid`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jitter {
    /// q: the sample points move by up to 1/(2q) voxel; 0: they stay at the centres.
    pub divisor: u32,
    /// The block of lines (along the two axes across the dominant one) that share a lattice
    /// point: q lines along the first axis whose whole number p (q times its slope, rounded) is
    /// prime to q, so that the block holds each of the face's q phases once; else q x q.
    pub block: [u32; 2],
    /// The slopes less p / q (for q > 1; else 0): how the crossings' phase within 1/q drifts
    /// from line to line.
    pub residuals: [f64; 2],
}

/// A thin solid's face's jitter from its `slopes` (dw/du and dw/dv of its plane, w along its
/// normal's dominant axis, in voxels): its divisor is the least q in 1 ..=
/// [`JITTER_DENOMINATORS`] whose multiples of both slopes lie within `tolerance` of whole
/// numbers, or 0 (no jitter) when none does. The product's tolerance is [`JITTER_TOLERANCE`].
/// As `glsl/voxelize_surface.frag` computes it.
pub fn jitter(slopes: [f64; 2], tolerance: f64) -> Jitter {
    let divisor = (1..=JITTER_DENOMINATORS)
        .find(|&q| {
            slopes.iter().all(|s| {
                let x = q as f64 * s;
                (x - x.round()).abs() <= tolerance
            })
        })
        .unwrap_or(0);
    let whole = slopes.map(|s| (divisor as f64 * s).round());
    let mut block = [1, 1];
    if divisor > 1 {
        let prime = |p: f64| greatest_common_divisor(divisor, p.abs() as u32 % divisor) == 1;
        block = if prime(whole[0]) {
            [divisor, 1]
        } else if prime(whole[1]) {
            [1, divisor]
        } else {
            [divisor, divisor]
        };
    }
    // q = 1 keeps the lattice as it is (no drift): taking the drift out there too spreads the
    // crossings evenly whatever the slopes, but measured worse on the random plates (docs/thin-solids.md).
    let residuals = if divisor > 1 {
        let q = divisor as f64;
        [slopes[0] - whole[0] / q, slopes[1] - whole[1] / q]
    } else {
        [0.0; 2]
    };
    Jitter {
        divisor,
        block,
        residuals,
    }
}

fn greatest_common_divisor(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        greatest_common_divisor(b, a % b)
    }
}

/// How far, in voxels, the sample points of the line of voxels at indices (`a`, `b`) on the two
/// axes across a face's dominant axis move along it from the voxels' centres under `jitter`,
/// as the GPU computes it: with divisor q, y = the lattice point of the line's block - 1/2,
/// plus the drift of the crossings' phase within 1/q (q times the residuals times the line's
/// indices), less the whole number nearest to y at the block's centre line (so that every
/// block's q phases are exactly 1/q apart: the crossings less the shifts spread evenly over a
/// voxel whatever the slopes); the shift is y / q, within 1/(2q) + the tolerance of 0. None
/// for divisor 0. The second value is the shift with the wrap the other way when the centre's
/// y lies within `margin` of a half (f32 may go either way there), else the same.
pub fn sample_shift(a: u32, b: u32, jitter: Jitter, margin: f64) -> [f64; 2] {
    if jitter.divisor == 0 {
        return [0.0; 2];
    }
    let q = jitter.divisor as f64;
    let [bu, bv] = jitter.block;
    let lattice = sample_offset(a / bu, b / bv) - 0.5;
    let drift = |x: f64, y: f64| q * (jitter.residuals[0] * x + jitter.residuals[1] * y);
    // The block's centre line decides the wrap, so that the block's q phases stay 1/q apart.
    let centre = |i: u32, n: u32| (i / n * n) as f64 + 0.5 * (n - 1) as f64;
    let at_centre = lattice + drift(centre(a, bu), centre(b, bv));
    let wrap = at_centre.round();
    let y = lattice + drift(a as f64, b as f64) - wrap;
    let other = if (at_centre - wrap).abs() > 0.5 - margin {
        y + (at_centre - wrap).signum()
    } else {
        y
    };
    [y / q, other / q]
}

/// Checks that `mesh` can be voxelized as a surface (see the module docs).
pub fn check_surface_mesh(name: &str, mesh: &MeshRef) -> Result<()> {
    let float_positions = SURFACE_POSITION_FORMATS.contains(&mesh.position_format);
    if !float_positions || mesh.vertex_offset % 4 != 0 || mesh.vertex_stride % 4 != 0 {
        return Err(Error::InvalidArgument(format!(
            "surface object '{name}': open meshes need R32G32B32(A32)_SFLOAT positions at a 4-byte-aligned offset and stride"
        )));
    }
    if let Some(ix) = mesh.indices {
        let size = match ix.index_type {
            vk::IndexType::UINT16 => 2,
            vk::IndexType::UINT32 => 4,
            other => {
                return Err(Error::InvalidArgument(format!(
                    "surface object '{name}': index type {other:?} is not UINT16 or UINT32"
                )))
            }
        };
        if ix.offset % size != 0 {
            return Err(Error::InvalidArgument(format!(
                "surface object '{name}': index offset {} is not a multiple of the index size",
                ix.offset
            )));
        }
    }
    Ok(())
}

/// Instances of each draw: the two halves of every triangle's column box.
const BOX_HALVES: u32 = 2;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    voxel_from_local: [f32; 16],
    raster: [f32; 2],
    first_vertex: u32,
    offset_floats: u32,
    stride_floats: u32,
    /// 1: a thin solid's mid-surface; 0: every face as is.
    thin_solid: u32,
    /// Along the face's counter-clockwise unit normal, object units: minus half the thickness.
    mid_surface_shift: f32,
    /// The thin solid's thickness in voxels.
    thickness_voxels: f32,
    /// 0: not indexed; 16 or 32: the index size.
    index_bits: u32,
    /// The mesh's first index, counting from the index buffer's start.
    first_index: u32,
    /// Added to each index.
    base_vertex: i32,
}

/// Position formats a surface mesh may have (the vertex shader reads floats from a storage
/// buffer).
pub const SURFACE_POSITION_FORMATS: [vk::Format; 2] = [
    vk::Format::R32G32B32_SFLOAT,
    vk::Format::R32G32B32A32_SFLOAT,
];

/// How wide a thin solid's thickened mid-surface is drawn (see [`Voxelization::ThinSolid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThinSolidWidth {
    /// The solid's own thickness: each line of voxels holds as many samples as the solid's
    /// length along it, on average, which keeps its volume (what the tangent-sphere estimator
    /// counts).
    #[default]
    Thickness,
    /// At least the finest voxel: one voxel of a single grid or of cascade level 0, half a
    /// voxel of level 1, 2^-l of level l. At the finest voxel each line of voxels along the
    /// face normal's dominant axis holds a sample, so the plate blocks every ray that crosses
    /// it (what the cosine estimator needs; a plate sampled by its true thickness lets most
    /// rays through its unsampled lines). A coarser level keeps that width in world units
    /// rather than a whole voxel of its own: thickened to a whole voxel there, a plate on
    /// another solid (a sidewalk on a road) grows by up to half a coarse voxel on each side,
    /// which is a large part of R and darkens everything around it (docs/cosine-estimator.md).
    AtLeastFinestVoxel {
        /// The cascade level drawn (0 for a single grid).
        level: u32,
    },
}

impl ThinSolidWidth {
    /// The width, in the grid's voxels, that a thin solid `thickness` voxels thick is drawn.
    pub fn drawn(self, thickness: f64) -> f64 {
        match self {
            ThinSolidWidth::Thickness => thickness,
            ThinSolidWidth::AtLeastFinestVoxel { level } => {
                thickness.max(0.5f64.powi(level.min(MAX_LEVELS) as i32))
            }
        }
    }
}

/// The surface pipelines (one per position format, all created by [`Self::new`]); each draw
/// pushes its vertex buffer as the storage-buffer descriptor, so nothing is kept per buffer.
pub struct SurfaceVoxelizer {
    ctx: Arc<Context>,
    grid: SliceGrid,
    /// One pipeline per format of [`SURFACE_POSITION_FORMATS`].
    pipelines: PipelineSet<vk::Format>,
    thin_width: ThinSolidWidth,
    /// Binding 0: the vertex buffer, read as floats; binding 1: the index buffer (the vertex
    /// buffer again for unindexed meshes). Kept alive with the pipelines built on it.
    _descriptors: PushDescriptorLayout,
}

impl SurfaceVoxelizer {
    /// The voxelizer for `grid`, drawing thin solids `thin_width` wide, with its pipelines
    /// created through `cache` (null for none).
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creation fails.
    pub fn new(
        ctx: &Arc<Context>,
        grid: &SliceGrid,
        thin_width: ThinSolidWidth,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let descriptors = PushDescriptorLayout::new(
            ctx,
            "voxelize surfaces",
            vk::ShaderStageFlags::VERTEX,
            &[vk::DescriptorType::STORAGE_BUFFER; 2],
        )?;
        let mut pipelines = PipelineSet::default();
        let n = grid.attachments();
        let formats = vec![SLAB_FORMAT; n as usize];
        for format in SURFACE_POSITION_FORMATS {
            let attribute = vk::VertexInputAttributeDescription {
                location: 0,
                binding: 0,
                format,
                offset: 0,
            };
            pipelines.get_or_create(format, || {
                Pipeline::graphics(
                    ctx,
                    &GraphicsDesc {
                        name: "voxelize surfaces",
                        vertex: shaders::VOXELIZE_SURFACE_VERT,
                        fragment: shaders::VOXELIZE_SURFACE_FRAG[(n - 1) as usize],
                        vertex_stride: position_bytes(format),
                        attributes: &[attribute],
                        color_formats: &formats,
                        logic_op: Some(vk::LogicOp::OR),
                        set_layouts: &[descriptors.layout()],
                        push_constant_size: std::mem::size_of::<Push>() as u32,
                        dynamic_vertex_stride: true,
                        cache,
                        ..Default::default()
                    },
                )
            })?;
        }
        Ok(Self {
            ctx: ctx.clone(),
            grid: *grid,
            pipelines,
            thin_width,
            _descriptors: descriptors,
        })
    }

    /// The width a thin solid `thickness` voxels thick is drawn (see [`ThinSolidWidth`]).
    fn thickness_voxels(&self, thickness: f64) -> f32 {
        self.thin_width.drawn(thickness) as f32
    }

    /// Records the surface draws among `draws` (checked by
    /// [`check_surface_mesh`]); must run inside the rendering of the slabs (viewport set), after
    /// the XOR draws.
    pub fn record(&self, cmd: vk::CommandBuffer, draws: &[VoxelDraw]) -> Result<()> {
        let d = &self.ctx.device;
        let (w, h) = self.grid.raster();
        for draw in draws.iter().filter(|d| d.surface) {
            let m = &draw.mesh;
            let pipeline = self.pipelines.get(m.position_format).ok_or_else(|| {
                Error::InvalidArgument(format!(
                    "surface position format {:?} is not one of {SURFACE_POSITION_FORMATS:?}",
                    m.position_format
                ))
            })?;
            pipeline.bind(cmd, &[]);
            let (index_buffer, index_bits, first_index) = match m.indices {
                Some(ix) => {
                    let (bits, size) = match ix.index_type {
                        vk::IndexType::UINT16 => (16, 2),
                        _ => (32, 4),
                    };
                    (ix.buffer, bits, (ix.offset / size) as u32 + m.first)
                }
                None => (m.vertex_buffer, 0, 0),
            };
            pipeline.push_descriptors(
                cmd,
                &[
                    Descriptor::StorageBuffer(m.vertex_buffer),
                    Descriptor::StorageBuffer(index_buffer),
                ],
            );
            let t = draw.thin_solid_thickness.unwrap_or(0.0);
            let push = Push {
                voxel_from_local: draw.voxel_from_object.as_mat4().to_cols_array(),
                raster: [w as f32, h as f32],
                // Indexed meshes are drawn from vertex 0, one vertex per index.
                first_vertex: if m.indices.is_some() { 0 } else { m.first },
                offset_floats: (m.vertex_offset / 4) as u32,
                stride_floats: m.vertex_stride / 4,
                thin_solid: draw.thin_solid_thickness.is_some() as u32,
                mid_surface_shift: (-t / 2.0) as f32,
                // The transform is a similarity: its scale is any axis's length.
                thickness_voxels: self
                    .thickness_voxels(t.abs() * draw.voxel_from_object.x_axis.truncate().length()),
                index_bits,
                first_index,
                base_vertex: m.base_vertex,
            };
            pipeline.push(cmd, &push);
            if m.indices.is_some() {
                // One vertex per index, from 0; the corners come through the index buffer, and
                // the attribute (stride 0: vertex 0, always in range) is ignored.
                unsafe {
                    d.cmd_bind_vertex_buffers2(
                        cmd,
                        0,
                        &[m.vertex_buffer],
                        &[m.vertex_offset],
                        None,
                        Some(&[0]),
                    );
                    d.cmd_draw(cmd, m.count, BOX_HALVES, 0, 0);
                }
            } else {
                m.bind_vertices(d, cmd);
                unsafe {
                    d.cmd_draw(cmd, m.count, BOX_HALVES, m.first, 0);
                }
            }
        }
        Ok(())
    }
}

impl Estimator {
    /// How the voxelizer draws thin solids at cascade `level` (0 for a single grid) for this
    /// estimator: by their volume for the sphere, opaque to the rays that cross them at the
    /// finest voxel for the cosine march.
    pub(crate) fn thin_solid_width(self, level: u32) -> ThinSolidWidth {
        match self {
            Estimator::Sphere => ThinSolidWidth::Thickness,
            Estimator::Cosine { .. } => ThinSolidWidth::AtLeastFinestVoxel { level },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thin_solids_are_drawn_at_least_the_finest_voxel_wide() {
        let at = |level| ThinSolidWidth::AtLeastFinestVoxel { level };
        assert_eq!(ThinSolidWidth::Thickness.drawn(0.3), 0.3);
        // A single grid or level 0: one voxel.
        assert_eq!(at(0).drawn(0.3), 1.0);
        // Level 2: a quarter of its voxel (level 0's), or the solid's own thickness if more.
        assert_eq!(at(2).drawn(0.1), 0.25);
        assert_eq!(at(2).drawn(0.6), 0.6);
    }

    #[test]
    fn simple_slopes_take_their_denominators() {
        let j = jitter([0.0, 0.1], JITTER_TOLERANCE);
        assert_eq!((j.divisor, j.block), (1, [1, 1]));
        let j = jitter([0.0, 1.0 / 3.0 + 0.01], JITTER_TOLERANCE);
        assert_eq!(
            (j.divisor, j.block),
            (3, [1, 3]),
            "blocks along the axis with p = 1"
        );
        let j = jitter([-0.5, 0.5], JITTER_TOLERANCE);
        assert_eq!((j.divisor, j.block), (2, [2, 1]));
        assert!((j.residuals[0]).abs() < 1e-12 && j.residuals[1].abs() < 1e-12);
        // (2 / 6, 3 / 6): q = 6, neither 2 nor 3 prime to it.
        let j = jitter([2.0 / 6.0 + 0.001, 0.5], 0.02);
        assert_eq!((j.divisor, j.block), (6, [6, 6]));
    }

    /// Where a face crosses its lines relative to their sample points, over a patch of lines:
    /// as even over a voxel as the slopes allow, whatever the slopes (the property that keeps a
    /// thin solid's volume), with the shifts within 1/(2q) of the centres.
    #[test]
    fn jittered_crossings_spread_evenly_over_a_voxel() {
        let (lines, bins) = (24u32, 8usize);
        // The worst bin's deviation from the mean, for faces of divisor q > 1, q = 1 (the
        // lattice as it is, its drift kept) and q = 0 (the slopes alone spread the crossings).
        let mut worst = [(0.0, [0.0; 2]); 3];
        for a in 0..=100 {
            for b in 0..=100 {
                let slopes = [a as f64 / 100.0 - 0.5, b as f64 / 100.0 - 0.3];
                let j = jitter(slopes, JITTER_TOLERANCE);
                let mut histogram = vec![0.0; bins];
                for u in 100..100 + lines {
                    for v in 300..300 + lines {
                        let [shift, _] = sample_shift(u, v, j, 0.0);
                        let limit = 0.5 / j.divisor.max(1) as f64 + JITTER_TOLERANCE;
                        assert!(shift.abs() <= limit + 1e-12, "{slopes:?} {j:?}: {shift}");
                        let crossing = 0.37 + slopes[0] * u as f64 + slopes[1] * v as f64;
                        let phase = (crossing - shift).rem_euclid(1.0);
                        histogram[((phase * bins as f64) as usize).min(bins - 1)] += 1.0;
                    }
                }
                let mean = (lines * lines) as f64 / bins as f64;
                let deviation = histogram
                    .iter()
                    .map(|h| (h - mean).abs() / mean)
                    .fold(0.0, f64::max);
                let kind = match j.divisor {
                    0 => 2,
                    1 => 1,
                    _ => 0,
                };
                if deviation > worst[kind].0 {
                    worst[kind] = (deviation, slopes);
                }
            }
        }
        eprintln!("worst bin deviation, q > 1 / q = 1 / q = 0: {worst:?}");
        assert!(worst[0].0 < 0.25, "{worst:?}");
    }
}
