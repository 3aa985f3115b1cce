//! CPU references for AO from the true meshes and the same camera (no voxels, no depth buffer):
//!
//! - **exact volumetric AO**: the empty fraction of the tangent sphere (centre p + R n, radius
//!   R) against the union of the scene's solids. Each column of a grid much finer than the
//!   slicemap runs along one world axis; the intervals between its ray/mesh crossings are the
//!   solids' inside, and the sphere's chord through the column is intersected with them exactly.
//!   The only approximation left is the quadrature over columns.
//! - **ray-traced AO**: cosine-weighted hemisphere visibility with a maximum distance (2R in the
//!   report), N rays per pixel.
//!
//! Rays go through obvhs's compressed wide BVH (f32, vertices relative to the scene's centre);
//! pixels and columns run in parallel with rayon.

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use crate::tooling::camera::Camera;
use crate::tooling::scene::thickness::{bvh_direction, bvh_point, bvh_triangles};
use crate::tooling::scene::Scene;
use glam::{DVec2, DVec3};
use indicatif::{ProgressBar, ProgressStyle};
use obvhs::cwbvh::{builder::build_cwbvh_from_tris, CwBvh};
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use rayon::prelude::*;
use std::time::Duration;

/// A point a camera ray hit: position, unit normal facing the camera (the file's normals
/// interpolated when it has them, else the face normal, as the G-buffer does) and distance.
#[derive(Debug, Clone, Copy)]
pub struct SurfacePoint {
    /// World-space hit point.
    pub position: DVec3,
    /// Unit normal, flipped to face the camera.
    pub normal: DVec3,
    /// Distance from the ray's origin (the eye; the near plane when orthographic) to `position`
    /// along the unit ray, in world units.
    pub distance: f64,
}

/// The scene's triangles in a BVH, with what each belongs to.
pub struct Tracer {
    bvh: CwBvh,
    /// In the BVH's primitive order, relative to `origin`.
    triangles: Vec<Triangle>,
    /// Per triangle, in the same order: object index, world corners, corner normals.
    object: Vec<u32>,
    corners: Vec<[DVec3; 3]>,
    normals: Vec<Option<[DVec3; 3]>>,
    origin: DVec3,
}

impl Tracer {
    /// Builds the BVH over every object's triangles, stored relative to the scene bounds'
    /// centre so f32 keeps precision far from the world origin.
    pub fn new(scene: &Scene) -> Self {
        let origin = scene.bounds().centre();
        let mut object = Vec::new();
        let mut corners = Vec::new();
        let mut normals = Vec::new();
        for (index, o) in scene.objects.iter().enumerate() {
            for (t, tri) in o.triangles.iter().enumerate() {
                object.push(index as u32);
                corners.push(o.triangle(t));
                normals.push(
                    o.normals
                        .as_ref()
                        .map(|n| tri.map(|i| n[i as usize].normalize_or_zero())),
                );
            }
        }
        let triangles = bvh_triangles(&corners, origin);
        let bvh = build_cwbvh_from_tris(
            &triangles,
            BvhBuildParams::medium_build(),
            &mut Duration::default(),
        );
        // Lay the triangles out in the BVH's order, so that a hit's primitive id indexes them.
        let order = &bvh.primitive_indices;
        let pick = |i: &u32| *i as usize;
        Self {
            triangles: order.iter().map(|i| triangles[pick(i)]).collect(),
            object: order.iter().map(|i| object[pick(i)]).collect(),
            corners: order.iter().map(|i| corners[pick(i)]).collect(),
            normals: order.iter().map(|i| normals[pick(i)]).collect(),
            bvh,
            origin,
        }
    }

    fn ray(&self, origin: DVec3, direction: DVec3, max: f64) -> Ray {
        Ray::new(
            bvh_point(origin, self.origin),
            bvh_direction(direction),
            0.0,
            max as f32,
        )
    }

    /// The nearest hit along a unit direction: distance and triangle.
    pub fn closest(&self, origin: DVec3, direction: DVec3, max: f64) -> Option<(f64, usize)> {
        let mut hit = RayHit::none();
        let ray = self.ray(origin, direction, max);
        self.bvh
            .ray_traverse(ray, &mut hit, |r, id| self.triangles[id].intersect(r))
            .then_some((hit.t as f64, hit.primitive_id as usize))
    }

    /// Whether anything lies within `max` along a unit direction.
    pub fn occluded(&self, origin: DVec3, direction: DVec3, max: f64) -> bool {
        let ray = self.ray(origin, direction, max);
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| self.triangles[id].intersect(r))
    }

    /// The union of the solids along a ray, as sorted disjoint intervals of distance. Each
    /// object's inside is the parity of its own crossings; a crossing found twice (a ray through
    /// a shared edge hits both triangles) counts once.
    pub fn inside_intervals(&self, origin: DVec3, direction: DVec3, max: f64) -> Vec<[f64; 2]> {
        let ray = self.ray(origin, direction, max);
        // (object, distance, entering)
        let mut crossings: Vec<(u32, f64, bool)> = Vec::new();
        self.bvh.ray_traverse_anyhit(ray, |r, id| {
            let t = self.triangles[id].intersect(r);
            if t.is_finite() {
                let c = self.corners[id];
                let facing = (c[1] - c[0]).cross(c[2] - c[0]).dot(direction);
                crossings.push((self.object[id], t as f64, facing < 0.0));
            }
        });
        crossings.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let tolerance = 1e-6 * max.max(1.0);
        let mut intervals = Vec::new();
        let mut previous: Option<(u32, f64, bool)> = None;
        let mut open: Option<f64> = None;
        for c in crossings {
            if let Some(p) = previous {
                if p.0 != c.0 {
                    open = None; // An unclosed interval of a broken mesh is dropped.
                } else if c.1 - p.1 < tolerance && c.2 == p.2 {
                    continue;
                }
            }
            previous = Some(c);
            open = match open {
                None => Some(c.1),
                Some(start) => {
                    intervals.push([start, c.1]);
                    None
                }
            };
        }
        intervals.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let mut merged: Vec<[f64; 2]> = Vec::with_capacity(intervals.len());
        for i in intervals {
            match merged.last_mut() {
                Some(last) if i[0] <= last[1] => last[1] = last[1].max(i[1]),
                _ => merged.push(i),
            }
        }
        merged
    }

    /// What the camera ray through pixel (i, j)'s centre hits, for an image of `width` x
    /// `height` looking at a scene with box `bounds` (the GPU's projection, from `Camera`).
    pub fn surface_points(
        &self,
        camera: &Camera,
        width: u32,
        height: u32,
        bounds: &Aabb,
    ) -> Vec<Option<SurfacePoint>> {
        let world_from_clip = camera.world_from_clip(width as f64 / height as f64, bounds);
        let reach = 4.0 * bounds.diagonal() + (camera.eye - bounds.centre()).length();
        (0..width * height)
            .into_par_iter()
            .map(|index| {
                let (i, j) = (index % width, index / width);
                let ndc = DVec2::new(
                    (i as f64 + 0.5) / width as f64 * 2.0 - 1.0,
                    (j as f64 + 0.5) / height as f64 * 2.0 - 1.0,
                );
                let (origin, direction) = camera.ray(&world_from_clip, ndc);
                let (t, tri) = self.closest(origin, direction, reach)?;
                let position = origin + direction * t;
                let c = self.corners[tri];
                let face = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
                let normal = match self.normals[tri] {
                    Some(n) => {
                        let w = barycentric(&c, position);
                        (n[0] * w.x + n[1] * w.y + n[2] * w.z).normalize_or_zero()
                    }
                    None => face,
                };
                let normal = if normal == DVec3::ZERO || !normal.is_finite() {
                    face
                } else {
                    normal
                };
                let normal = if normal.dot(direction) > 0.0 {
                    -normal
                } else {
                    normal
                };
                Some(SurfacePoint {
                    position,
                    normal,
                    distance: t,
                })
            })
            .collect()
    }

    /// Cosine-weighted hemisphere visibility at `point` within `max_distance`, from `rays`
    /// directions: a Hammersley set turned per pixel (`seed`) by a Cranley-Patterson rotation.
    pub fn ray_traced_ao(
        &self,
        point: &SurfacePoint,
        max_distance: f64,
        rays: u32,
        seed: u32,
    ) -> f64 {
        self.ray_traced_visibility(point, max_distance, rays, seed)
            .0
    }

    /// [`Self::ray_traced_ao`] at each of a view's `surface` points, seeded by the pixel's index
    /// (1 where a pixel sees no geometry), in parallel.
    pub fn ray_traced_pixels(
        &self,
        surface: &[Option<SurfacePoint>],
        max_distance: f64,
        rays: u32,
        progress: bool,
    ) -> Vec<f64> {
        let bar = progress_bar(progress, surface.len() as u64, "ray-traced");
        let ray_traced = surface
            .par_iter()
            .enumerate()
            .map(|(index, s)| {
                bar.inc(1);
                s.map_or(1.0, |s| {
                    self.ray_traced_ao(&s, max_distance, rays, index as u32)
                })
            })
            .collect();
        bar.finish_and_clear();
        ray_traced
    }

    /// [`Self::ray_traced_ao`] and the ray-traced bent normal: the unit mean of the unblocked
    /// directions (the normal when none is).
    pub fn ray_traced_visibility(
        &self,
        point: &SurfacePoint,
        max_distance: f64,
        rays: u32,
        seed: u32,
    ) -> (f64, DVec3) {
        let n = point.normal;
        let (t, b) = tangent_frame(n);
        let rotation = DVec2::new(hash01(seed, 0), hash01(seed, 1));
        // Off the surface by a small fraction of the reach: f32 vertices relative to the scene
        // centre are good to about 1e-6 units.
        let origin = point.position + n * (1e-3 * max_distance);
        let (mut visible, mut bent) = (0u32, DVec3::ZERO);
        for k in 0..rays {
            let u1 = ((k as f64 + 0.5) / rays as f64 + rotation.x).fract();
            let u2 = (radical_inverse(k) + rotation.y).fract();
            let r = u1.sqrt();
            let phi = std::f64::consts::TAU * u2;
            let d = t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).sqrt();
            if !self.occluded(origin, d, max_distance) {
                visible += 1;
                bent += d;
            }
        }
        let bent = if visible > 0 { bent.normalize() } else { n };
        (visible as f64 / rays as f64, bent)
    }
}

/// Barycentric weights of `p` (on the triangle's plane) in triangle `c`.
fn barycentric(c: &[DVec3; 3], p: DVec3) -> DVec3 {
    let n = (c[1] - c[0]).cross(c[2] - c[0]);
    let area = n.length_squared();
    if area <= 0.0 {
        return DVec3::splat(1.0 / 3.0);
    }
    let w0 = (c[1] - p).cross(c[2] - p).dot(n) / area;
    let w1 = (c[2] - p).cross(c[0] - p).dot(n) / area;
    DVec3::new(w0, w1, 1.0 - w0 - w1)
}

fn tangent_frame(n: DVec3) -> (DVec3, DVec3) {
    let helper = if n.z.abs() < 0.9 { DVec3::Z } else { DVec3::X };
    let t = helper.cross(n).normalize();
    (t, n.cross(t))
}

fn radical_inverse(mut i: u32) -> f64 {
    i = i.reverse_bits();
    i as f64 / 4294967296.0
}

/// A hash of (seed, k) in [0, 1) (PCG-style integer mixing): deterministic per pixel.
fn hash01(seed: u32, k: u32) -> f64 {
    let mut v = seed
        .wrapping_mul(747796405)
        .wrapping_add(k.wrapping_mul(2891336453))
        .wrapping_add(1);
    v ^= v >> 16;
    v = v.wrapping_mul(0x7feb352d);
    v ^= v >> 15;
    v = v.wrapping_mul(0x846ca68b);
    v ^= v >> 16;
    v as f64 / 4294967296.0
}

/// Where the exact reference's columns lie: lines along one world axis, `spacing` apart on a
/// jittered square lattice over a padded scene box. [`ColumnField`] traces every column of it;
/// the sparse reference (`super::sparse`) traces only those its pixels' balls cross. Both
/// integrate a ball with [`Self::ball_filled`], so that on the same lattice they agree exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColumnLattice {
    /// World axis the columns run along, and the two that index them.
    axis: usize,
    across: [usize; 2],
    /// World position (along `across`) of column (0, 0)'s line.
    origin: DVec2,
    spacing: f64,
    /// Columns along `across`; columns beyond them lie outside the padded box and are empty.
    dims: [usize; 2],
    /// World coordinate along `axis` where every column starts; the intervals are distances
    /// from there.
    start: f64,
    /// Every column's length from `start`: through the padded box and one spacing beyond.
    length: f64,
}

/// Columns sit a little off the half-integer positions of the grid: built-in meshes have
/// vertices on round coordinates, and a column exactly on a diagonal edge would meet both of
/// its triangles at once (or neither).
const COLUMN_JITTER: [f64; 2] = [0.5137, 0.5291];

impl ColumnLattice {
    /// Columns `spacing` apart along world `axis` (0, 1 or 2 for x, y, z) over `bounds` padded
    /// by `margin`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an axis over 2, a spacing or margin that is not finite and
    /// positive (margin: not negative), or a box that is not valid.
    pub fn along(axis: usize, bounds: &Aabb, margin: f64, spacing: f64) -> Result<Self> {
        if axis > 2 {
            return Err(Error::InvalidArgument(format!(
                "column axis must be 0, 1 or 2, got {axis}"
            )));
        }
        if !(spacing.is_finite() && spacing > 0.0 && margin.is_finite() && margin >= 0.0) {
            return Err(Error::InvalidArgument(format!(
                "column spacing must be positive and the margin not negative, got {spacing} and \
                 {margin}"
            )));
        }
        if !bounds.is_valid() {
            return Err(Error::Scene(format!(
                "the scene's box is not a finite box: {bounds:?}"
            )));
        }
        Ok(Self::unchecked(axis, bounds, margin, spacing))
    }

    /// Columns along the world axis that needs the fewest (the box's longest, so each column is
    /// long and there are few of them), as the exact reference lays them ([`exact_lattice`]).
    ///
    /// # Errors
    /// As [`Self::along`].
    pub fn fewest_columns(bounds: &Aabb, margin: f64, spacing: f64) -> Result<Self> {
        Self::along(
            Self::fewest_columns_axis(bounds, margin, spacing),
            bounds,
            margin,
            spacing,
        )
    }

    fn fewest_columns_axis(bounds: &Aabb, margin: f64, spacing: f64) -> usize {
        (0..3)
            .min_by_key(|&a| {
                let l = Self::unchecked(a, bounds, margin, spacing);
                l.columns()
            })
            .unwrap_or(1)
    }

    fn unchecked(axis: usize, bounds: &Aabb, margin: f64, spacing: f64) -> Self {
        let extent = bounds.max - bounds.min + DVec3::splat(2.0 * margin);
        // Saturating: a box far too large for columns still gets a count, to be refused by it.
        let count = |a: usize| ((extent[a] / spacing).ceil() as usize).saturating_add(1);
        let across = [(axis + 1) % 3, (axis + 2) % 3];
        let low = bounds.min - DVec3::splat(margin);
        Self {
            axis,
            across,
            origin: DVec2::new(
                low[across[0]] + COLUMN_JITTER[0] * spacing,
                low[across[1]] + COLUMN_JITTER[1] * spacing,
            ),
            spacing,
            dims: [count(across[0]), count(across[1])],
            start: low[axis] - spacing,
            length: extent[axis] + 2.0 * spacing,
        }
    }

    /// The world axis the columns run along.
    pub fn axis(&self) -> usize {
        self.axis
    }

    /// The distance between neighbouring columns.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }

    /// How many columns the padded box holds along the two axes across the columns.
    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }

    /// How many columns the lattice holds (saturating).
    pub fn columns(&self) -> usize {
        self.dims[0].saturating_mul(self.dims[1])
    }

    /// Whether column (i, j) lies inside the padded box (only those can meet a solid).
    pub fn contains(&self, i: i64, j: i64) -> bool {
        i >= 0 && j >= 0 && (i as usize) < self.dims[0] && (j as usize) < self.dims[1]
    }

    /// The solids' inside along column (i, j): sorted disjoint intervals of distance from the
    /// column's start (see [`Tracer::inside_intervals`]).
    pub fn trace(&self, tracer: &Tracer, i: usize, j: usize) -> Vec<[f64; 2]> {
        let mut direction = DVec3::ZERO;
        direction[self.axis] = 1.0;
        tracer.inside_intervals(self.column_start(i, j), direction, self.length)
    }

    /// Where column (i, j) starts: its intervals are distances from this point along the
    /// column's axis (+1).
    pub fn column_start(&self, i: usize, j: usize) -> DVec3 {
        let mut o = DVec3::ZERO;
        o[self.axis] = self.start;
        o[self.across[0]] = self.origin.x + i as f64 * self.spacing;
        o[self.across[1]] = self.origin.y + j as f64 * self.spacing;
        o
    }

    /// Calls `visit(i, j)` for every column inside the padded box whose line passes within `r`
    /// of `c`: exactly the columns [`Self::ball_filled`] asks `column` for.
    pub fn for_ball_columns(&self, c: DVec3, r: f64, mut visit: impl FnMut(usize, usize)) {
        self.ball_chords(c, r, |i, j, _, _, _| {
            if self.contains(i, j) {
                visit(i as usize, j as usize);
            }
        });
    }

    /// Every column whose line passes within `r` of `c`, in a fixed order: (i, j), its offsets
    /// (du, dv) from `c` across the columns and its chord's half length h.
    fn ball_chords(&self, c: DVec3, r: f64, mut chord: impl FnMut(i64, i64, f64, f64, f64)) {
        let cu = (c[self.across[0]] - self.origin.x) / self.spacing;
        let cv = (c[self.across[1]] - self.origin.y) / self.spacing;
        let rc = r / self.spacing;
        for i in (cu - rc).ceil() as i64..=(cu + rc).floor() as i64 {
            let du = (i as f64 - cu) * self.spacing;
            for j in (cv - rc).ceil() as i64..=(cv + rc).floor() as i64 {
                let dv = (j as f64 - cv) * self.spacing;
                let d2 = du * du + dv * dv;
                if d2 >= r * r {
                    continue;
                }
                chord(i, j, du, dv, (r * r - d2).sqrt());
            }
        }
    }

    /// What fills the ball (centre `c`, radius `r`), column by column: the chords' total
    /// length, the filled length and the filled part's first moment about `c`. `column(i, j)`
    /// gives the intervals of a column inside the padded box (as [`Self::trace`] does);
    /// columns beyond it are empty.
    pub fn ball_filled<'a>(
        &self,
        c: DVec3,
        r: f64,
        column: impl Fn(usize, usize) -> &'a [[f64; 2]],
    ) -> BallFill {
        let ca = c[self.axis] - self.start;
        let (mut filled, mut total) = (0.0, 0.0);
        let mut moment = DVec3::ZERO;
        self.ball_chords(c, r, |i, j, du, dv, h| {
            total += 2.0 * h;
            if !self.contains(i, j) {
                return; // Beyond the padded box: empty.
            }
            let (lo, hi) = (ca - h, ca + h);
            for iv in column(i as usize, j as usize) {
                let (a, b) = (lo.max(iv[0]), hi.min(iv[1]));
                if b > a {
                    filled += b - a;
                    moment[self.across[0]] += du * (b - a);
                    moment[self.across[1]] += dv * (b - a);
                    // The overlap [a, b] about ca.
                    moment[self.axis] += (b - a) * (0.5 * (a + b) - ca);
                }
            }
        });
        BallFill {
            total,
            filled,
            moment,
        }
    }
}

/// The solids' inside along every column of a [`ColumnLattice`]: the exact volumetric
/// reference's data for a scene small enough to trace whole.
pub struct ColumnField {
    lattice: ColumnLattice,
    intervals: Vec<Vec<[f64; 2]>>,
}

impl ColumnField {
    /// Every column of `lattice`, traced in parallel.
    pub fn on(tracer: &Tracer, lattice: ColumnLattice) -> Self {
        let [n0, n1] = lattice.dims;
        let intervals = (0..n0 * n1)
            .into_par_iter()
            .map(|index| lattice.trace(tracer, index % n0, index / n0))
            .collect();
        Self { lattice, intervals }
    }

    /// The lattice the columns lie on.
    pub fn lattice(&self) -> &ColumnLattice {
        &self.lattice
    }

    /// The empty fraction of the ball (centre `c`, radius `r`): over every column whose line
    /// passes within r of c, the chord's length outside the solids over the chord's length.
    pub fn ball_empty_fraction(&self, c: DVec3, r: f64) -> f64 {
        self.ball_filled(c, r).empty_fraction()
    }

    /// What fills the ball (centre `c`, radius `r`), column by column (see
    /// [`ColumnLattice::ball_filled`]).
    pub fn ball_filled(&self, c: DVec3, r: f64) -> BallFill {
        let n0 = self.lattice.dims[0];
        self.lattice
            .ball_filled(c, r, |i, j| &self.intervals[j * n0 + i])
    }
}

/// What fills a ball, measured along columns ([`ColumnField::ball_filled`]): lengths summed
/// over the columns (a volume over the column spacing squared).
#[derive(Debug, Clone, Copy)]
pub struct BallFill {
    /// The chords' total length.
    pub total: f64,
    /// Their length inside the solids.
    pub filled: f64,
    /// The filled part's first moment about the ball's centre (world axes).
    pub moment: DVec3,
}

impl BallFill {
    /// The empty fraction, 1 for a ball no column crosses.
    pub fn empty_fraction(&self) -> f64 {
        if self.total > 0.0 {
            1.0 - self.filled / self.total
        } else {
            1.0
        }
    }

    /// The bent normal for a ball of radius `r` tangent at the shaded point with unit normal
    /// `n` (centre p + r n): the unit vector from p to the centroid of the empty part. The
    /// ball's own moment about its centre is zero, so the empty part's is minus the filled
    /// part's: (empty length) (centroid - p) = (empty length) r n - moment. `n` where nothing
    /// is filled, and where (almost) nothing is empty.
    pub fn bent_normal(&self, n: DVec3, r: f64) -> DVec3 {
        let empty = self.total - self.filled;
        if empty <= 1.0e-4 * self.total {
            return n;
        }
        (empty * r * n - self.moment).try_normalize().unwrap_or(n)
    }
}

/// How the references are computed.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceOptions {
    /// Columns per R of the exact reference's grid (the slicemap has 2 to 8 voxels per R).
    pub columns_per_radius: f64,
    /// Rays per pixel of the ray-traced reference.
    pub rays: u32,
    /// Maximum ray distance, in units of R.
    pub max_distance_in_r: f64,
    /// Show progress bars on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

impl Default for ReferenceOptions {
    fn default() -> Self {
        Self {
            columns_per_radius: 32.0,
            rays: 256,
            max_distance_in_r: 2.0,
            progress: false,
        }
    }
}

/// Both references for one view, row 0 at the top, 1 = unoccluded (also where no geometry is
/// seen, as on the GPU).
pub struct References {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Per pixel, what the camera ray through its centre hits; `None` where it sees no geometry.
    pub surface: Vec<Option<SurfacePoint>>,
    /// Per pixel, the exact volumetric AO: empty fraction of the tangent sphere, in [0, 1].
    pub exact: Vec<f64>,
    /// Per pixel, the exact bent normal of the same ball (see [`BallFill::bent_normal`]); zero
    /// where no geometry is seen.
    pub bent_normals: Vec<DVec3>,
    /// Per pixel, the ray-traced AO: cosine-weighted visibility within
    /// `max_distance_in_r` x R, in [0, 1].
    pub ray_traced: Vec<f64>,
    /// Pixels left out of error statistics: no geometry, or next to a depth discontinuity or
    /// the background (see `silhouette_mask`).
    pub silhouette: Vec<bool>,
}

/// A progress bar on stderr for `len` steps of `what`, hidden unless `show`.
pub(crate) fn progress_bar(show: bool, len: u64, what: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} {eta}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// A reference's view: a valid camera, an image of at least one pixel, a finite positive R.
pub(crate) fn check_view(camera: &Camera, width: u32, height: u32, radius: f64) -> Result<()> {
    camera.validate()?;
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Error::InvalidArgument(format!(
            "radius must be a positive number, got {radius}"
        )));
    }
    if width == 0 || height == 0 {
        return Err(Error::InvalidArgument(format!(
            "image size must be at least 1x1, got {width}x{height}"
        )));
    }
    Ok(())
}

/// The columns the exact reference traces for a scene within `bounds` at tangent-sphere radius
/// `radius`: `options.columns_per_radius` per R, over the box padded by 2R and one spacing (the
/// farthest a tangent sphere on the scene reaches), along the axis that needs the fewest.
///
/// # Errors
/// As [`ColumnLattice::fewest_columns`].
pub fn exact_lattice(
    bounds: &Aabb,
    radius: f64,
    options: &ReferenceOptions,
) -> Result<ColumnLattice> {
    let spacing = radius / options.columns_per_radius;
    ColumnLattice::fewest_columns(bounds, 2.0 * radius + spacing, spacing)
}

/// Computes both references for `scene` seen by `camera` at `width` x `height`, with tangent
/// sphere radius `radius`.
pub fn references(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    options: &ReferenceOptions,
) -> Result<References> {
    check_view(camera, width, height, radius)?;
    if !(options.columns_per_radius >= 1.0 && options.rays >= 1) {
        return Err(Error::InvalidArgument(
            "references need at least one column per radius and one ray per pixel".into(),
        ));
    }
    let tracer = Tracer::new(scene);
    let bounds = scene.bounds();
    let surface = tracer.surface_points(camera, width, height, &bounds);
    let field = ColumnField::on(&tracer, exact_lattice(&bounds, radius, options)?);
    let pixels = surface.len() as u64;
    let bar = progress_bar(options.progress, pixels, "exact volumetric");
    let (exact, bent_normals) = surface
        .par_iter()
        .map(|s| {
            bar.inc(1);
            s.map_or((1.0, DVec3::ZERO), |s| {
                let fill = field.ball_filled(s.position + s.normal * radius, radius);
                (fill.empty_fraction(), fill.bent_normal(s.normal, radius))
            })
        })
        .unzip();
    bar.finish_and_clear();
    let max_distance = options.max_distance_in_r * radius;
    let ray_traced =
        tracer.ray_traced_pixels(&surface, max_distance, options.rays, options.progress);
    let silhouette = silhouette_mask(&surface, width, height, radius);
    Ok(References {
        width,
        height,
        surface,
        exact,
        bent_normals,
        ray_traced,
        silhouette,
    })
}

/// Marks pixels that see no geometry, or whose 4-neighbour sees none or lies more than R / 4
/// off this pixel's tangent plane (a depth discontinuity: which surface the GPU's raster and
/// the CPU's ray pick there may differ), then grows the mark by one pixel. Creases and contacts
/// (a floor meeting a wall) stay in: the neighbour is then near the plane.
pub fn silhouette_mask(
    surface: &[Option<SurfacePoint>],
    width: u32,
    height: u32,
    radius: f64,
) -> Vec<bool> {
    let (w, h) = (width as i64, height as i64);
    let at = |i: i64, j: i64| -> Option<&Option<SurfacePoint>> {
        (i >= 0 && j >= 0 && i < w && j < h).then(|| &surface[(j * w + i) as usize])
    };
    let edge: Vec<bool> = (0..w * h)
        .map(|index| {
            let (i, j) = (index % w, index / w);
            let Some(p) = surface[index as usize] else {
                return true;
            };
            [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(di, dj)| {
                match at(i + di, j + dj) {
                    None => false, // The image border is no discontinuity.
                    Some(None) => true,
                    Some(Some(q)) => (q.position - p.position).dot(p.normal).abs() > 0.25 * radius,
                }
            })
        })
        .collect();
    (0..w * h)
        .map(|index| {
            let (i, j) = (index % w, index / w);
            (-1..=1).any(|dj| {
                (-1..=1).any(|di| {
                    let (x, y) = (i + di, j + dj);
                    x >= 0 && y >= 0 && x < w && y < h && edge[(y * w + x) as usize]
                })
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::Tracer;
    use crate::tooling::scene::{cuboid, Scene};
    use glam::DVec3;

    #[test]
    fn a_ray_with_negative_zero_components_still_hits() {
        let scene = Scene::new(vec![cuboid("box", DVec3::splat(-1.0), DVec3::splat(1.0))]).unwrap();
        let tracer = Tracer::new(&scene);
        let origin = DVec3::new(0.25, 5.0, 0.25);
        for direction in [DVec3::new(0.0, -1.0, 0.0), DVec3::new(-0.0, -1.0, -0.0)] {
            let hit = tracer.closest(origin, direction, 100.0);
            assert!(
                hit.is_some_and(|(t, _)| (t - 4.0).abs() < 1e-5),
                "{direction:?}: {hit:?}"
            );
        }
    }
}
