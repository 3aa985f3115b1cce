//! The exact volumetric reference for open worlds, and the open-world error metric against it.
//!
//! [`references`](super::ao::references) traces every column of a lattice over the whole scene
//! box: at 32 columns per R a 2 km city would need some 10^12 columns. A view only needs the
//! columns its pixels' tangent spheres cross, so [`sparse_exact`] traces only those: it marks
//! them in 8 x 8 tiles of the lattice (a 64-bit mask per tile, in a hash map keyed by tile),
//! traces each needed tile's marked columns once (tiles in parallel), and integrates every
//! pixel's ball with the same code as the dense field ([`ColumnLattice::ball_filled`]). On the
//! same lattice the two agree exactly; the sparse one runs its columns along the scene box's
//! thinnest axis by default (y for a city: short columns, each crossing a few objects).

use super::ao::{check_view, progress_bar, silhouette_mask, ColumnLattice, SurfacePoint, Tracer};
use crate::error::{Error, Result};
use crate::tooling::camera::Camera;
use crate::tooling::scene::Scene;
use glam::DVec3;
use rayon::prelude::*;
use std::cell::Cell;
use std::collections::HashMap;

/// Which world axis the sparse reference's columns run along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ColumnAxis {
    /// The scene box's thinnest axis: the shortest columns, crossing the fewest objects.
    #[default]
    Thinnest,
    /// The dense field's choice ([`ColumnLattice::fewest_columns`]): the same lattice as
    /// [`references`](super::ao::references), to check one against the other.
    FewestColumns,
    /// World axis 0, 1 or 2 (x, y, z).
    World(usize),
}

/// How [`sparse_exact_with`] computes the reference.
#[derive(Debug, Clone, Copy)]
pub struct SparseOptions {
    /// Columns per R (the dense reference's default is 32). Against the dense reference at 32,
    /// `builtin:default` at 64 x 64 reads E = 0.029 at 8 and 0.006 at 16 (the dense one's own
    /// quadrature error is about 0.005): the default is 16, whose cost is small next to the
    /// 2 km city's view at 512 x 512 (seconds on two cores).
    pub columns_per_radius: f64,
    /// Which way the columns run.
    pub axis: ColumnAxis,
    /// Show progress bars on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

impl Default for SparseOptions {
    fn default() -> Self {
        Self {
            columns_per_radius: 16.0,
            axis: ColumnAxis::Thinnest,
            progress: false,
        }
    }
}

/// The exact volumetric AO of one view, row 0 at the top, 1 = unoccluded (also where no
/// geometry is seen, as on the GPU).
#[derive(Debug, Clone)]
pub struct SparseReference {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Per pixel, what the camera ray through its centre hits; `None` where it sees no geometry.
    pub surface: Vec<Option<SurfacePoint>>,
    /// Per pixel, the exact volumetric AO: the empty fraction of the tangent sphere (centre
    /// p + R n), in [0, 1].
    pub exact: Vec<f64>,
    /// Pixels left out of error statistics (see [`silhouette_mask`]).
    pub silhouette: Vec<bool>,
    /// The lattice the columns were taken from.
    pub lattice: ColumnLattice,
    /// How many columns were traced (out of the lattice's `dims()[0] * dims()[1]`).
    pub columns_traced: usize,
}

/// Side of a tile of columns: 8 x 8 columns, one bit each in a `u64`.
const TILE: usize = 8;

/// A tile's traced columns: `mask` says which; column k of them (in bit order) has intervals
/// `intervals[offsets[k]..offsets[k + 1]]`.
struct Tile {
    mask: u64,
    offsets: Vec<u32>,
    intervals: Vec<[f64; 2]>,
}

fn tile_of(i: usize, j: usize) -> ((u32, u32), u32) {
    (
        ((i / TILE) as u32, (j / TILE) as u32),
        ((j % TILE) * TILE + i % TILE) as u32,
    )
}

impl Tile {
    fn trace(lattice: &ColumnLattice, tracer: &Tracer, key: (u32, u32), mask: u64) -> Self {
        let mut offsets = Vec::with_capacity(mask.count_ones() as usize + 1);
        let mut intervals = Vec::new();
        offsets.push(0);
        for bit in 0..64 {
            if mask >> bit & 1 == 0 {
                continue;
            }
            let i = key.0 as usize * TILE + bit % TILE;
            let j = key.1 as usize * TILE + bit / TILE;
            intervals.extend(lattice.trace(tracer, i, j));
            offsets.push(intervals.len() as u32);
        }
        Self {
            mask,
            offsets,
            intervals,
        }
    }

    /// Column `bit`'s intervals: empty for a column not traced (every column a ball asks for
    /// was marked by the same enumeration, so that never happens).
    fn column(&self, bit: u32) -> &[[f64; 2]] {
        if self.mask >> bit & 1 == 0 {
            debug_assert!(false, "column {bit} was not traced");
            return &[];
        }
        let k = (self.mask & ((1u64 << bit) - 1)).count_ones() as usize;
        &self.intervals[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }
}

/// The exact volumetric AO of `scene` seen by `camera` at `width` x `height`, tangent sphere
/// radius `radius`, `columns_per_radius` columns per R along the scene box's thinnest axis,
/// tracing only the columns the pixels' balls cross (see the module's doc).
///
/// # Errors
/// [`Error::InvalidArgument`] for an invalid camera, a radius that is not finite and positive,
/// an empty image or fewer than one column per radius (or NaN).
pub fn sparse_exact(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    columns_per_radius: f64,
    progress: bool,
) -> Result<SparseReference> {
    let options = SparseOptions {
        columns_per_radius,
        axis: ColumnAxis::Thinnest,
        progress,
    };
    sparse_exact_with(scene, camera, width, height, radius, &options)
}

/// [`sparse_exact`] with the column axis chosen by `options`.
///
/// # Errors
/// As [`sparse_exact`], and [`Error::InvalidArgument`] for a world axis over 2.
pub fn sparse_exact_with(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    options: &SparseOptions,
) -> Result<SparseReference> {
    check_view(camera, width, height, radius)?;
    let cpr = options.columns_per_radius;
    if !(cpr.is_finite() && cpr >= 1.0) {
        return Err(Error::InvalidArgument(format!(
            "the exact reference needs at least one column per radius, got {cpr}"
        )));
    }
    let bounds = scene.bounds();
    // The dense reference's padding: a ball tangent at the box's face reaches 2R out.
    let spacing = radius / cpr;
    let margin = 2.0 * radius + spacing;
    let lattice = match options.axis {
        ColumnAxis::Thinnest => {
            let extent = bounds.max - bounds.min;
            let axis = (0..3)
                .min_by(|&a, &b| extent[a].total_cmp(&extent[b]))
                .unwrap_or(1);
            ColumnLattice::along(axis, &bounds, margin, spacing)?
        }
        ColumnAxis::FewestColumns => ColumnLattice::fewest_columns(&bounds, margin, spacing)?,
        ColumnAxis::World(axis) => ColumnLattice::along(axis, &bounds, margin, spacing)?,
    };

    let tracer = Tracer::new(scene);
    let surface = tracer.surface_points(camera, width, height, &bounds);
    let centres: Vec<Option<DVec3>> = surface
        .iter()
        .map(|s| s.map(|s| s.position + s.normal * radius))
        .collect();

    // Mark the columns every ball crosses, tile by tile. A ball spans at most 2 cpr + 1
    // columns a side, so a few tiles; pairs from all balls are sorted and OR-ed by tile.
    let mut needs: Vec<((u32, u32), u64)> = centres
        .par_iter()
        .flat_map_iter(|c| {
            let mut local: Vec<((u32, u32), u64)> = Vec::new();
            if let Some(c) = c {
                let mut last = 0;
                lattice.for_ball_columns(*c, radius, |i, j| {
                    let (key, bit) = tile_of(i, j);
                    // Runs along j stay in one tile: try the last one before searching.
                    if local.get(last).is_none_or(|(k, _)| *k != key) {
                        last = match local.iter().position(|(k, _)| *k == key) {
                            Some(p) => p,
                            None => {
                                local.push((key, 0));
                                local.len() - 1
                            }
                        };
                    }
                    local[last].1 |= 1 << bit;
                });
            }
            local
        })
        .collect();
    needs.par_sort_unstable_by_key(|(key, _)| *key);
    let mut merged: Vec<((u32, u32), u64)> = Vec::new();
    for (key, mask) in needs {
        match merged.last_mut() {
            Some((k, m)) if *k == key => *m |= mask,
            _ => merged.push((key, mask)),
        }
    }
    let columns_traced = merged.iter().map(|(_, m)| m.count_ones() as usize).sum();

    let bar = progress_bar(options.progress, merged.len() as u64, "column tiles");
    let tiles: HashMap<(u32, u32), Tile> = merged
        .into_par_iter()
        .map(|(key, mask)| {
            bar.inc(1);
            (key, Tile::trace(&lattice, &tracer, key, mask))
        })
        .collect();
    bar.finish_and_clear();

    let bar = progress_bar(options.progress, centres.len() as u64, "exact volumetric");
    let exact = centres
        .par_iter()
        .map(|c| {
            bar.inc(1);
            c.map_or(1.0, |c| {
                // The ball asks for columns in runs along j, mostly of one tile: remember the
                // last tile rather than hash every column's key.
                let last: Cell<Option<((u32, u32), &Tile)>> = Cell::new(None);
                lattice
                    .ball_filled(c, radius, |i, j| {
                        let (key, bit) = tile_of(i, j);
                        let tile = match last.get() {
                            Some((k, t)) if k == key => Some(t),
                            _ => tiles.get(&key).inspect(|t| last.set(Some((key, t)))),
                        };
                        tile.map_or(&[], |t| t.column(bit))
                    })
                    .empty_fraction()
            })
        })
        .collect();
    bar.finish_and_clear();
    let silhouette = silhouette_mask(&surface, width, height, radius);
    Ok(SparseReference {
        width,
        height,
        surface,
        exact,
        silhouette,
        lattice,
        columns_traced,
    })
}

/// The open-world errors of an AO image against the exact reference of the same view.
///
/// E is the summed absolute error over the summed reference occlusion (1 - ref), over the
/// pixels outside the silhouette mask: relative to how much occlusion there is to get right, so
/// a scene mostly unoccluded (a city seen from afar) cannot hide its errors in the mean. When
/// the reference has no occlusion in the set (sum (1 - ref) = 0, or no pixels) E is NaN: the
/// relative error is undefined there, and a NaN fails every `E <= goal` check instead of
/// passing it. `far_darkening` is NaN where no pixel qualifies, for the same reason; the pixel
/// counts say which sets were empty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpenWorldError {
    /// E over every pixel outside the silhouette mask.
    pub e_image: f64,
    /// E over those whose surface point lies within 20 R of the eye.
    pub e_near: f64,
    /// Mean (1 - AO) over those farther than 200 R from the eye whose reference is 1 (within
    /// 1e-9): darkening the method adds where nothing occludes, far away.
    pub far_darkening: f64,
    /// sum (1 - ref) over every pixel outside the silhouette mask: E's denominator, the
    /// occlusion there is to get right. Where it is a few units, E is a ratio of small sums.
    pub reference_occlusion: f64,
    /// Pixels outside the silhouette mask.
    pub pixels: usize,
    /// Of those, the ones within 20 R of the eye.
    pub near_pixels: usize,
    /// Of those, the ones farther than 200 R whose reference is 1.
    pub far_unoccluded_pixels: usize,
}

/// Distance from the eye, in units of R, within which a pixel counts as near.
pub const NEAR_IN_R: f64 = 20.0;
/// Distance from the eye, in units of R, beyond which a pixel counts as far.
pub const FAR_IN_R: f64 = 200.0;
/// A reference value at least `1 - UNOCCLUDED_TOLERANCE` counts as unoccluded.
pub const UNOCCLUDED_TOLERANCE: f64 = 1e-9;

/// [`OpenWorldError`] of `ao` (one value per pixel, row 0 at the top, 1 = unoccluded) against
/// `reference`, for a camera at `eye` and tangent sphere radius `radius`. Distances are from
/// `eye` to each pixel's surface point.
///
/// # Panics
/// If `ao` does not hold one value per pixel of `reference`: a caller's bug, not input.
pub fn open_world_error(
    ao: &[f32],
    reference: &SparseReference,
    eye: DVec3,
    radius: f64,
) -> OpenWorldError {
    open_world_error_against(
        ao,
        &reference.surface,
        &reference.silhouette,
        &reference.exact,
        eye,
        radius,
    )
}

/// The ray-traced reference at a view's pixels: cosine-weighted visibility within 2R
/// ([`Tracer::ray_traced_ao`], `rays` directions a pixel seeded by its index, as `render
/// --score` traces it), the cosine estimator's quantity; with the pixels' surface points and
/// silhouette mask, as the exact reference has them.
#[derive(Debug, Clone)]
pub struct RayTracedReference {
    /// Per pixel, what the camera ray through its centre hits; `None` where it sees no geometry.
    pub surface: Vec<Option<SurfacePoint>>,
    /// Per pixel, the ray-traced AO in [0, 1] (1 where it sees no geometry).
    pub ray_traced: Vec<f64>,
    /// Pixels left out of error statistics (see [`silhouette_mask`]).
    pub silhouette: Vec<bool>,
}

/// [`RayTracedReference`] of `camera`'s `width` x `height` view of `scene` at radius `radius`.
///
/// # Errors
/// [`Error::InvalidArgument`] for a bad view or radius, or no rays.
pub fn ray_traced_view(
    scene: &Scene,
    camera: &Camera,
    width: u32,
    height: u32,
    radius: f64,
    rays: u32,
    progress: bool,
) -> Result<RayTracedReference> {
    check_view(camera, width, height, radius)?;
    if rays == 0 {
        return Err(Error::InvalidArgument(
            "the ray-traced reference needs at least one ray a pixel".into(),
        ));
    }
    let tracer = Tracer::new(scene);
    let surface = tracer.surface_points(camera, width, height, &scene.bounds());
    let ray_traced = tracer.ray_traced_pixels(&surface, 2.0 * radius, rays, progress);
    let silhouette = silhouette_mask(&surface, width, height, radius);
    Ok(RayTracedReference {
        surface,
        ray_traced,
        silhouette,
    })
}

/// [`OpenWorldError`] of `ao` against `reference` (one value per pixel, 1 = unoccluded) at the
/// pixels' `surface` points, leaving out the `silhouette` pixels; see [`open_world_error`].
///
/// # Panics
/// If the four do not hold one value per pixel each: a caller's bug, not input.
pub fn open_world_error_against(
    ao: &[f32],
    surface: &[Option<SurfacePoint>],
    silhouette: &[bool],
    reference: &[f64],
    eye: DVec3,
    radius: f64,
) -> OpenWorldError {
    assert!(
        ao.len() == reference.len() && surface.len() == ao.len() && silhouette.len() == ao.len(),
        "open_world_error: one AO value per reference pixel"
    );
    let ratio = |error: f64, occlusion: f64| {
        if occlusion > 0.0 {
            error / occlusion
        } else {
            f64::NAN
        }
    };
    let (near, far) = (NEAR_IN_R * radius, FAR_IN_R * radius);
    let (mut error, mut occlusion, mut near_error, mut near_occlusion) = (0.0, 0.0, 0.0, 0.0);
    let mut darkening = 0.0;
    let (mut pixels, mut near_pixels, mut far_unoccluded_pixels) = (0, 0, 0);
    for (index, (&a, &r)) in ao.iter().zip(reference).enumerate() {
        let Some(s) = surface[index] else {
            continue;
        };
        if silhouette[index] {
            continue;
        }
        let a = a as f64;
        let distance = (s.position - eye).length();
        pixels += 1;
        error += (a - r).abs();
        occlusion += 1.0 - r;
        if distance <= near {
            near_pixels += 1;
            near_error += (a - r).abs();
            near_occlusion += 1.0 - r;
        }
        if distance > far && r >= 1.0 - UNOCCLUDED_TOLERANCE {
            far_unoccluded_pixels += 1;
            darkening += 1.0 - a;
        }
    }
    OpenWorldError {
        e_image: ratio(error, occlusion),
        e_near: ratio(near_error, near_occlusion),
        far_darkening: if far_unoccluded_pixels > 0 {
            darkening / far_unoccluded_pixels as f64
        } else {
            f64::NAN
        },
        reference_occlusion: occlusion,
        pixels,
        near_pixels,
        far_unoccluded_pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bounds::Aabb;

    const R: f64 = 0.5;

    /// A reference of hand-made pixels along +x from an eye at the origin: (distance in R,
    /// reference value, silhouette), and `None` for a pixel that sees nothing.
    fn reference(pixels: &[Option<(f64, f64, bool)>]) -> SparseReference {
        let unit = Aabb {
            min: DVec3::ZERO,
            max: DVec3::ONE,
        };
        let surface = pixels
            .iter()
            .map(|p| {
                p.map(|(d, _, _)| SurfacePoint {
                    position: DVec3::new(d * R, 0.0, 0.0),
                    normal: DVec3::NEG_X,
                    distance: d * R,
                })
            })
            .collect();
        SparseReference {
            width: pixels.len() as u32,
            height: 1,
            surface,
            exact: pixels.iter().map(|p| p.map_or(1.0, |p| p.1)).collect(),
            silhouette: pixels.iter().map(|p| p.is_none_or(|p| p.2)).collect(),
            lattice: ColumnLattice::along(1, &unit, 0.0, 1.0).unwrap(),
            columns_traced: 0,
        }
    }

    #[test]
    fn the_error_sums_over_the_right_pixels() {
        let pixels = [
            Some((2.0, 0.6, false)),           // near, |0.5 - 0.6| = 0.1 of 0.4 occlusion
            Some((20.0, 1.0, false)),          // near (at 20 R exactly), 0.1 of none
            Some((50.0, 0.8, false)),          // neither, no error, 0.2 occlusion
            Some((200.0, 1.0, false)),         // at 200 R exactly: not far
            Some((300.0, 1.0, false)),         // far and unoccluded: darkened by 0.03
            Some((300.0, 1.0 - 1e-12, false)), // far, unoccluded within 1e-9: not darkened
            Some((300.0, 0.99, false)),        // far but occluded: 0.49 of 0.01
            Some((3.0, 1.0, true)),            // silhouette: its error is left out
            None,                              // no geometry: left out
        ];
        let ao = [0.5f32, 0.9, 0.8, 1.0, 0.97, 1.0, 0.5, 0.0, 0.0];
        let e = open_world_error(&ao, &reference(&pixels), DVec3::ZERO, R);
        assert_eq!(
            (e.pixels, e.near_pixels, e.far_unoccluded_pixels),
            (7, 2, 2)
        );
        // Errors 0.1 + 0.1 + 0.03 + 1e-12 + 0.49 over occlusion 0.4 + 0.2 + 1e-12 + 0.01.
        let tolerance = 1e-6; // The AO values are f32.
        assert!((e.e_image - 0.72 / 0.61).abs() < tolerance, "{e:?}");
        assert!((e.reference_occlusion - 0.61).abs() < 1e-9, "{e:?}");
        assert!((e.e_near - 0.2 / 0.4).abs() < tolerance, "{e:?}");
        assert!((e.far_darkening - 0.03 / 2.0).abs() < tolerance, "{e:?}");
    }

    #[test]
    fn an_error_without_occlusion_to_measure_is_nan() {
        // Nothing occluded in the reference, nothing far: E and the darkening are undefined,
        // and must fail a goal check rather than pass it.
        let pixels = [Some((2.0, 1.0, false)), Some((40.0, 1.0, false)), None];
        let e = open_world_error(&[0.9, 1.0, 1.0], &reference(&pixels), DVec3::ZERO, R);
        assert!(e.e_image.is_nan() && e.e_near.is_nan() && e.far_darkening.is_nan());
        assert_eq!(e.reference_occlusion, 0.0);
        assert_eq!(
            (e.pixels, e.near_pixels, e.far_unoccluded_pixels),
            (2, 1, 0)
        );
        let goal_met = e.e_image <= 0.1;
        assert!(!goal_met);
        // A perfect AO image has E = 0, and one that sees no occlusion at all E = 1.
        let pixels = [Some((2.0, 0.7, false)), Some((400.0, 1.0, false))];
        let r = reference(&pixels);
        let perfect = open_world_error(&[0.7, 1.0], &r, DVec3::ZERO, R);
        assert!(perfect.e_image.abs() < 1e-6 && perfect.far_darkening == 0.0);
        let blind = open_world_error(&[1.0, 1.0], &r, DVec3::ZERO, R);
        assert!((blind.e_image - 1.0).abs() < 1e-6 && (blind.e_near - 1.0).abs() < 1e-6);
    }

    #[test]
    fn distances_are_from_the_eye_given() {
        // The same pixels seen from an eye 300 R away along -x: all far, none near.
        let pixels = [Some((2.0, 1.0, false)), Some((3.0, 0.5, false))];
        let eye = DVec3::new(-300.0 * R, 0.0, 0.0);
        let e = open_world_error(&[0.8, 0.5], &reference(&pixels), eye, R);
        assert_eq!((e.near_pixels, e.far_unoccluded_pixels), (0, 1));
        assert!((e.far_darkening - 0.2).abs() < 1e-6 && e.e_near.is_nan());
    }

    #[test]
    #[should_panic(expected = "one AO value per reference pixel")]
    fn an_image_of_another_size_is_refused() {
        let pixels = [Some((2.0, 1.0, false))];
        open_world_error(&[1.0, 1.0], &reference(&pixels), DVec3::ZERO, R);
    }
}
