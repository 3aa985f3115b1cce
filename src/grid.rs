//! `SliceGrid`: the voxel grid fitted to a scene, and the mapping between world space and the
//! slicemap's (u, v, w) voxel coordinates.
//!
//! The depth axis `w` is the world axis that needs the fewest slices; `u` and `v` follow it
//! cyclically (w = z: u = x, v = y; w = x: u = y, v = z; w = y: u = z, v = x), so (u, v, w) is
//! right-handed. Voxel (i, j, k) covers [i, i+1) x [j, j+1) x [k, k+1) in those coordinates; its
//! centre is (i + 0.5, j + 0.5, k + 0.5).

use crate::bounds::Aabb;
use crate::error::{Error, Result};
use glam::{DMat4, DVec3, DVec4};

/// Slices per RGBA32UI attachment.
pub const SLICES_PER_ATTACHMENT: u32 = 128;
/// Colour attachments the voxelizer may use (the slicemap technique's limit: 1024 slices).
pub const MAX_ATTACHMENTS: u32 = 8;
/// Most slices a grid may have along its depth axis (1024).
pub const MAX_SLICES: u32 = SLICES_PER_ATTACHMENT * MAX_ATTACHMENTS;
/// Voxel counts this close above a whole number round down to it (see `SliceGrid::fit`).
const COUNT_SNAP_VOXELS: f64 = 1e-4;
/// A plane this close to a voxel face (in voxels) already lies on it.
const PLANE_SNAP_VOXELS: f64 = 1e-6;
/// Axis-aligned faces whose coordinates differ by at most this (relative to the larger, or
/// absolute below 1) lie on one plane.
const PLANE_MERGE: f64 = 1e-6;

/// Per world axis (x, y, z), a coordinate through which the finest voxels' faces pass: the
/// floor of a city, the main walls of a building. Voxels are filled by their centres, so a face
/// between two centres is voxelized up to half a voxel from where it is, and the AO of the
/// creases it makes (a wall's foot on the floor) moves with it; on a voxel face it is exact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatticePlanes(pub [Option<f64>; 3]);

impl LatticePlanes {
    /// No plane on any axis: the grid is centred on the scene's box.
    pub const NONE: Self = Self([None; 3]);

    /// Only the plane across world axis `axis` (0 = x, 1 = y, 2 = z).
    pub fn along(self, axis: usize) -> Self {
        let mut planes = Self::NONE;
        if axis < 3 {
            planes.0[axis] = self.0[axis];
        }
        planes
    }

    /// The planes of a scene of `triangles` (world-space corners): per axis, the coordinate of
    /// the faces perpendicular to it with the most total area; none on an axis without such
    /// faces.
    pub fn heaviest(triangles: impl IntoIterator<Item = [DVec3; 3]>) -> Self {
        let mut faces: [Vec<(f64, f64)>; 3] = Default::default();
        for [a, b, c] in triangles {
            let n = (b - a).cross(c - a);
            let area = 0.5 * n.length();
            if !(area.is_finite() && area > 0.0) {
                continue;
            }
            for (axis, list) in faces.iter_mut().enumerate() {
                // Perpendicular to the axis: the other two components vanish (to rounding).
                if n[axis].abs() >= (1.0 - 1e-9) * 2.0 * area {
                    list.push(((a[axis] + b[axis] + c[axis]) / 3.0, area));
                }
            }
        }
        Self(faces.map(|mut list| {
            list.sort_by(|x, y| x.0.total_cmp(&y.0));
            let mut best: Option<(f64, f64)> = None;
            let mut i = 0;
            while i < list.len() {
                let (start, mut area) = list[i];
                let mut j = i + 1;
                while j < list.len() && list[j].0 - start <= PLANE_MERGE * start.abs().max(1.0) {
                    area += list[j].1;
                    j += 1;
                }
                if best.is_none_or(|(_, a)| area > a) {
                    best = Some((start, area));
                }
                i = j;
            }
            best.map(|(c, _)| c)
        }))
    }
}

/// A cubic-voxel grid over the scene's padded box, with the slicemap's axis assignment (see
/// docs/design.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceGrid {
    /// World position of the grid's corner (voxel coordinates 0, 0, 0). Kept in f64; the GPU
    /// only sees positions relative to it.
    pub origin: DVec3,
    /// Edge of one cubic voxel, world units.
    pub voxel: f64,
    /// Voxels along world x, y, z.
    pub dims: [u32; 3],
    /// World axis (0 = x, 1 = y, 2 = z) of the slicemap's depth.
    pub depth_axis: usize,
}

/// Device limits the grid must respect.
#[derive(Debug, Clone, Copy)]
pub struct GridLimits {
    /// Largest raster (u or v) extent: min(maxImageDimension2D, maxFramebufferWidth/Height).
    pub max_raster: u32,
}

impl Default for GridLimits {
    fn default() -> Self {
        Self { max_raster: 16384 }
    }
}

impl SliceGrid {
    /// Fits a grid of voxel size `radius / voxels_per_radius` to `bounds` padded by `radius`,
    /// so that tangent spheres near the border see empty space.
    ///
    /// ```
    /// use glam::DVec3;
    /// use slicemap_ao::{GridLimits, SliceGrid};
    /// use slicemap_ao::Aabb;
    ///
    /// // A flat room: 20 x 3 x 20 units, R = 0.5 at 4 voxels per radius.
    /// let room = Aabb { min: DVec3::new(-10.0, 0.0, -10.0), max: DVec3::new(10.0, 3.0, 10.0) };
    /// let grid = SliceGrid::fit(&room, 0.5, 4.0, GridLimits::default()).unwrap();
    /// assert_eq!(grid.depth_axis_name(), "y"); // the axis with the fewest slices
    /// assert_eq!(grid.slices(), 32);            // (3 + 2 * 0.5) / 0.125
    /// assert_eq!(grid.attachments(), 1);        // 32 slices fit one RGBA32UI attachment
    /// assert_eq!(grid.slab_bytes(), 168 * 168 * 16);
    /// ```
    pub fn fit(
        bounds: &Aabb,
        radius: f64,
        voxels_per_radius: f64,
        limits: GridLimits,
    ) -> Result<Self> {
        Self::fit_through(
            bounds,
            radius,
            voxels_per_radius,
            limits,
            &LatticePlanes::NONE,
        )
    }

    /// [`Self::fit`], with a voxel face through each of `planes` (see [`Self::through`]).
    ///
    /// # Errors
    /// As [`Self::fit`].
    pub fn fit_through(
        bounds: &Aabb,
        radius: f64,
        voxels_per_radius: f64,
        limits: GridLimits,
        planes: &LatticePlanes,
    ) -> Result<Self> {
        let lattice = Self::lattice(bounds, radius, voxels_per_radius)?.through(planes);
        let (dims, depth_axis) = (lattice.dims, lattice.depth_axis);
        let extent = bounds.max - bounds.min;
        if dims[depth_axis] > MAX_SLICES {
            // dims = ceil(e K / R + 2K) <= MAX_SLICES  <=>  R >= e K / (MAX_SLICES - 2K).
            let k = voxels_per_radius;
            // Fewest slices on the thinnest axis, and a raster within the limit on the others
            // (else the suggestion would fail again, on the raster).
            let r_min = (extent.min_element() * k / (MAX_SLICES as f64 - 2.0 * k))
                .max(extent.max_element() * k / (limits.max_raster as f64 - 2.0 * k));
            return Err(Error::Grid(format!(
                "radius {radius} needs {} slices along every axis, more than {MAX_SLICES}; the smallest radius that fits is {}",
                dims[depth_axis],
                round_up_3(r_min)
            )));
        }
        let grid = lattice;
        let (w, h) = grid.raster();
        if w.max(h) > limits.max_raster {
            let e = extent[grid.axes()[if w >= h { 0 } else { 1 }]];
            let k = voxels_per_radius;
            let r_min = e * k / (limits.max_raster as f64 - 2.0 * k);
            return Err(Error::Grid(format!(
                "radius {radius} needs a {w}x{h} voxel raster, more than the device's {}; the smallest radius that fits is {}",
                limits.max_raster,
                round_up_3(r_min)
            )));
        }
        Ok(grid)
    }

    /// The grid [`Self::fit`] would fit, without the device's limits: its dims may be any size
    /// (saturated at `u32::MAX`). Cascades anchor their lattice at its origin, so that their
    /// finest level voxelizes the voxels the single grid would.
    ///
    /// # Errors
    /// As [`Self::fit`] for a bad radius, voxels per radius or bounds.
    pub fn lattice(bounds: &Aabb, radius: f64, voxels_per_radius: f64) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::InvalidArgument(format!(
                "radius must be a positive number, got {radius}"
            )));
        }
        if !(voxels_per_radius.is_finite() && (1.0..=64.0).contains(&voxels_per_radius)) {
            return Err(Error::InvalidArgument(format!(
                "voxels per radius must be between 1 and 64, got {voxels_per_radius}"
            )));
        }
        if !bounds.is_valid() {
            return Err(Error::Scene(
                "the scene has no finite, non-empty bounding box".into(),
            ));
        }
        let voxel = radius / voxels_per_radius;
        let extent = bounds.max - bounds.min;
        let mut dims = [0u32; 3];
        for a in 0..3 {
            // A count within rounding of a whole number is that number: the same scene moved
            // far from the origin (f64 extents off by |position| * 1e-16) keeps the same grid.
            // The padding may be short by the snap, a negligible fraction of R.
            let n = ((extent[a] + 2.0 * radius) / voxel - COUNT_SNAP_VOXELS).ceil();
            // Anything beyond u32 is over every limit anyway; saturate to keep the error path.
            dims[a] = if n.is_finite() {
                n.clamp(1.0, u32::MAX as f64) as u32
            } else {
                u32::MAX
            };
        }
        // Prefer z, then y, then x on ties: any fixed order keeps the choice deterministic.
        let depth_axis = [2usize, 1, 0]
            .into_iter()
            .min_by_key(|&a| dims[a])
            .unwrap_or(2);
        // Centre the grid on the box, so that the padding is the same on both sides.
        let size = DVec3::new(dims[0] as f64, dims[1] as f64, dims[2] as f64) * voxel;
        let origin = (bounds.min + bounds.max) * 0.5 - size * 0.5;
        Ok(Self {
            origin,
            voxel,
            dims,
            depth_axis,
        })
    }

    /// The grid moved back by less than a voxel, and made a voxel longer, along each axis that
    /// `planes` names, so that a voxel face lies on that plane and the grid still covers what it
    /// covered. A solid's face on such a plane is voxelized exactly where it is, not up to half
    /// a voxel off (voxels are filled by their centres). Other axes are left as they are.
    pub fn through(mut self, planes: &LatticePlanes) -> Self {
        for (a, plane) in planes.0.iter().enumerate() {
            let Some(c) = plane.filter(|c| c.is_finite()) else {
                continue;
            };
            let back = (self.origin[a] - c).rem_euclid(self.voxel);
            // Within rounding of a face already: left as it is.
            let tolerance = PLANE_SNAP_VOXELS * self.voxel;
            if back > tolerance && back < self.voxel - tolerance {
                self.origin[a] -= back;
                self.dims[a] = self.dims[a].saturating_add(1);
            }
        }
        self
    }

    /// World axes of (u, v, w).
    pub fn axes(&self) -> [usize; 3] {
        let w = self.depth_axis;
        [(w + 1) % 3, (w + 2) % 3, w]
    }

    /// Raster size (u, v) of the voxelizer.
    pub fn raster(&self) -> (u32, u32) {
        let [u, v, _] = self.axes();
        (self.dims[u], self.dims[v])
    }

    /// Voxels along the depth axis `w`.
    pub fn slices(&self) -> u32 {
        self.dims[self.depth_axis]
    }

    /// RGBA32UI attachments needed: only as many as the slices.
    pub fn attachments(&self) -> u32 {
        self.slices().div_ceil(SLICES_PER_ATTACHMENT)
    }

    /// Bytes of one slab image (RGBA32UI, one layer per attachment, over the raster).
    pub fn slab_bytes(&self) -> u64 {
        let (w, h) = self.raster();
        w as u64 * h as u64 * self.attachments() as u64 * 16
    }

    /// "x", "y" or "z": the depth axis, for reports.
    pub fn depth_axis_name(&self) -> &'static str {
        ["x", "y", "z"][self.depth_axis]
    }

    /// Maps world positions, given relative to `local_origin`, to (u, v, w) voxel coordinates.
    /// Built in f64 so that far-from-origin scenes keep their precision once cast to f32.
    pub fn voxel_from_local(&self, local_origin: DVec3) -> DMat4 {
        self.voxel_from_world() * DMat4::from_translation(local_origin)
    }

    /// Maps world positions to (u, v, w) voxel coordinates (in f64).
    pub fn voxel_from_world(&self) -> DMat4 {
        let [u, v, w] = self.axes();
        let row = |a: usize| {
            let mut r = DVec4::ZERO;
            r[a] = 1.0 / self.voxel;
            r[3] = -self.origin[a] / self.voxel;
            r
        };
        DMat4::from_cols_array_2d(&[
            row(u).into(),
            row(v).into(),
            row(w).into(),
            [0.0, 0.0, 0.0, 1.0],
        ])
        .transpose()
    }

    /// World direction to (u, v, w) direction (a permutation).
    pub fn permute(&self, d: DVec3) -> DVec3 {
        let [u, v, w] = self.axes();
        DVec3::new(d[u], d[v], d[w])
    }
}

fn round_up_3(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return x;
    }
    let scale = 10f64.powf(x.log10().floor() - 2.0);
    (x / scale).ceil() * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds(min: [f64; 3], max: [f64; 3]) -> Aabb {
        Aabb {
            min: DVec3::from(min),
            max: DVec3::from(max),
        }
    }

    #[test]
    fn flat_scene_takes_its_thin_axis_as_depth_and_one_attachment() {
        let g = SliceGrid::fit(
            &bounds([-10.0, 0.0, -10.0], [10.0, 1.0, 10.0]),
            0.5,
            4.0,
            GridLimits::default(),
        )
        .unwrap();
        assert_eq!(g.depth_axis, 1);
        assert_eq!(g.attachments(), 1);
        assert_eq!(g.dims[1], 16); // (1 + 2*0.5) / 0.125
        let p = g.voxel_from_world().transform_point3(g.origin);
        assert!(p.length() < 1e-12);
    }

    #[test]
    fn too_fine_everywhere_names_a_radius_that_fits() {
        let b = bounds([0.0; 3], [100.0; 3]);
        let err = SliceGrid::fit(&b, 0.1, 4.0, GridLimits::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains("smallest radius that fits is"), "{err}");
        let r: f64 = err.rsplit(' ').next().unwrap().parse().unwrap();
        assert!(SliceGrid::fit(&b, r, 4.0, GridLimits::default()).is_ok());
        assert!(SliceGrid::fit(&b, r * 0.98, 4.0, GridLimits::default()).is_err());
    }

    /// The two triangles of an axis-aligned rectangle perpendicular to `axis` at `c`.
    fn rectangle(axis: usize, c: f64, size: f64) -> [[DVec3; 3]; 2] {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        let corner = |x: f64, y: f64| {
            let mut p = DVec3::ZERO;
            p[axis] = c;
            p[a] = x;
            p[b] = y;
            p
        };
        [
            [corner(0.0, 0.0), corner(size, 0.0), corner(size, size)],
            [corner(0.0, 0.0), corner(size, size), corner(0.0, size)],
        ]
    }

    #[test]
    fn the_heaviest_plane_of_each_axis_is_found() {
        let mut triangles = Vec::new();
        // Along y: a floor at 0.15 (4 x 4) outweighs two at 0 (2 x 2 each, merged).
        triangles.extend(rectangle(1, 0.15, 4.0));
        triangles.extend(rectangle(1, 0.0, 2.0));
        triangles.extend(rectangle(1, 1e-9, 2.0));
        // Along x: one wall; a slanted triangle counts on no axis.
        triangles.extend(rectangle(0, -3.25, 1.0));
        triangles.push([
            DVec3::ZERO,
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 1.0),
        ]);
        let planes = LatticePlanes::heaviest(triangles.clone());
        assert_eq!(planes.0[0], Some(-3.25));
        assert_eq!(planes.0[1], Some(0.15));
        assert_eq!(planes.0[2], None);
        // Two more floors at 0 (now 16 in all) win.
        triangles.extend(rectangle(1, 0.0, 2.0));
        triangles.extend(rectangle(1, 0.0, 2.0));
        let planes = LatticePlanes::heaviest(triangles);
        assert!(planes.0[1].unwrap().abs() < 1e-6, "{:?}", planes.0[1]);
    }

    #[test]
    fn a_grid_through_a_plane_has_a_face_on_it_and_covers_what_it_covered() {
        let b = bounds([-10.0, -2.0, -10.0], [10.0, 3.0, 10.0]);
        let centred = SliceGrid::fit(&b, 0.5, 4.0, GridLimits::default()).unwrap();
        let planes = LatticePlanes([None, Some(0.15), Some(-1234.567)]);
        let g = SliceGrid::fit_through(&b, 0.5, 4.0, GridLimits::default(), &planes).unwrap();
        for (a, plane) in planes.0.iter().enumerate() {
            let end = |g: &SliceGrid| g.origin[a] + g.dims[a] as f64 * g.voxel;
            assert!(g.origin[a] <= centred.origin[a] && end(&g) >= end(&centred));
            match plane {
                Some(c) => {
                    let k = (c - g.origin[a]) / g.voxel;
                    assert!((k - k.round()).abs() < 1e-9, "axis {a}: {k}");
                    assert!(centred.origin[a] - g.origin[a] < g.voxel);
                }
                None => assert_eq!(
                    (g.origin[a], g.dims[a]),
                    (centred.origin[a], centred.dims[a])
                ),
            }
        }
        // A plane already on a face leaves the grid as it is.
        let on_face = centred.origin.y + 7.0 * centred.voxel;
        let same = centred.through(&LatticePlanes([None, Some(on_face), None]));
        assert_eq!(same, centred);
    }
}
