//! CPU references, in f64: a solid voxelizer with the GPU's rounding rule (the union of the
//! scene's closed solids, and the surfaces of its open meshes), used to check the GPU slicemap
//! bit for bit.

use crate::grid::SliceGrid;
use crate::passes::voxelize_surface::{
    is_mid_surface_face, jitter, sample_shift, Jitter, Voxelization, JITTER_TOLERANCE,
    MID_SURFACE_LEAN,
};
use crate::tooling::scene::Scene;
use glam::{DVec2, DVec3};

/// A voxelization on the CPU. Voxel (i, j, k) is at index (k * height + j) * width + i.
pub struct CpuSlicemap {
    /// Raster width (the grid's u extent).
    pub width: u32,
    /// Raster height (the grid's v extent).
    pub height: u32,
    /// Slices along w.
    pub slices: u32,
    /// Whether each voxel's centre lies inside a solid, at [`Self::index`].
    pub filled: Vec<bool>,
    /// Voxels the GPU may legitimately get either way: a slice centre within float rounding
    /// of a surface, or a column centre within rasterizer precision of a triangle edge.
    pub ambiguous: Vec<bool>,
}

impl CpuSlicemap {
    /// Index of voxel (i, j, k) in `filled` and `ambiguous`.
    pub fn index(&self, i: u32, j: u32, k: u32) -> usize {
        ((k * self.height + j) * self.width + i) as usize
    }
}

/// How close (in pixels) a column centre may come to a triangle edge before the rasterizer's
/// fixed-point snapping (8 subpixel bits on llvmpipe: vertices move by up to 1/512 pixel)
/// could decide coverage either way.
const EDGE_EPSILON_PX: f64 = 0.004;
/// How close (in voxels) a surface may come to a slice centre before f32 interpolation could
/// round either way.
const DEPTH_EPSILON_VOXELS: f64 = 2e-3;

/// Where coverage is also decided, around each column centre (pixels): four points at
/// 2.24 x `EDGE_EPSILON_PX`, so that any edge within `EDGE_EPSILON_PX` of the centre lies
/// between the centre and one of them. The GPU's snapped rasterizer decides as at some point
/// that close: a voxel whose fill differs between the samples is ambiguous.
const COVERAGE_SAMPLES: [DVec2; 5] = {
    let e = EDGE_EPSILON_PX;
    [
        DVec2::new(0.0, 0.0),
        DVec2::new(2.0 * e, e),
        DVec2::new(-e, 2.0 * e),
        DVec2::new(-2.0 * e, -e),
        DVec2::new(e, -2.0 * e),
    ]
};

/// A triangle crossing a column: its depth, whether it counts at each coverage sample (the
/// CPU's own decision, with a watertight fill rule; sample 0 is the column centre), and the
/// depth range around it within which the GPU may decide a slice either way.
#[derive(Clone, Copy)]
struct Crossing {
    depth: f64,
    counts: [bool; COVERAGE_SAMPLES.len()],
    slack: f64,
}

/// The voxelization of `scene` on `grid`. Closed objects: voxel k of column (i, j) is filled
/// when its centre lies inside the object, by the parity of its crossings at or before it.
/// Open objects (`Scene::voxelization`): voxel (i, j, k) is filled when a triangle meets
/// [i, i+1] x [j, j+1] x [k, k+1) (see `add_surface`). Solids thinner than a voxel: the voxels
/// whose sample point lies within their thickened mid-surface (`add_mid_surface`). Vertices go
/// through the same f32 rounding as the GPU's vertex buffer.
pub fn voxelize(scene: &Scene, grid: &SliceGrid) -> CpuSlicemap {
    let (w, h) = grid.raster();
    let slices = grid.slices();
    let n = (w * h * slices) as usize;
    let mut out = CpuSlicemap {
        width: w,
        height: h,
        slices,
        filled: vec![false; n],
        ambiguous: vec![false; n],
    };
    let mut columns: Vec<Vec<Crossing>> = vec![Vec::new(); (w * h) as usize];
    for (index, object) in scene.objects.iter().enumerate() {
        columns.iter_mut().for_each(Vec::clear);
        let local_origin = object.bounds().centre();
        let m = grid.voxel_from_local(local_origin);
        // The vertex buffer's f32 position, relative to the object's local origin.
        let local = |p: DVec3| {
            let l = p - local_origin;
            DVec3::new(l.x as f32 as f64, l.y as f32 as f64, l.z as f32 as f64)
        };
        let to_grid = |p: DVec3| m.transform_point3(local(p));
        match scene.voxelization(index, grid) {
            Voxelization::Surface => {
                for t in 0..object.triangles.len() {
                    add_surface(&mut out, object.triangle(t).map(to_grid));
                }
                continue;
            }
            Voxelization::ThinSolid { thickness } => {
                let thickness_voxels = thickness.abs() / grid.voxel;
                for t in 0..object.triangles.len() {
                    let corners = object.triangle(t).map(local);
                    let to_grid = |p| m.transform_point3(p);
                    add_mid_surface(&mut out, corners, thickness, thickness_voxels, to_grid);
                }
                continue;
            }
            Voxelization::Solid => {}
        }
        for t in 0..object.triangles.len() {
            let [a, b, c] = object.triangle(t).map(to_grid);
            add_crossings(&mut columns, w, h, a, b, c);
        }
        for j in 0..h {
            for i in 0..w {
                let col = &mut columns[(j * w + i) as usize];
                if col.is_empty() {
                    continue;
                }
                col.sort_by(|x, y| x.depth.total_cmp(&y.depth));
                let mut next = 0;
                // Parity per coverage sample; where the samples disagree, the GPU's parity
                // may be any of theirs.
                let mut inside = [false; COVERAGE_SAMPLES.len()];
                for k in 0..slices {
                    let centre = k as f64 + 0.5;
                    while next < col.len() && col[next].depth <= centre {
                        for (parity, counts) in inside.iter_mut().zip(col[next].counts) {
                            *parity ^= counts;
                        }
                        next += 1;
                    }
                    let idx = out.index(i, j, k);
                    out.filled[idx] |= inside[0];
                    let undecided = inside.iter().any(|&x| x != inside[0]);
                    if undecided || col.iter().any(|x| (x.depth - centre).abs() < x.slack) {
                        out.ambiguous[idx] = true;
                    }
                }
            }
        }
    }
    out
}

/// One face of a thin solid's mid-surface (see `Voxelization::ThinSolid`), given by its
/// corners in object space: when `is_mid_surface_face` selects it, moved by half of
/// `thickness` into the solid; then each voxel whose sample point lies within half of
/// `thickness_voxels` of the moved face's plane, its foot on the plane inside the face, is
/// set, as `glsl/voxelize_surface.frag` does in f32. A face within rounding of edge-on to the
/// lean direction may go either way: its voxels are ambiguous.
fn add_mid_surface(
    out: &mut CpuSlicemap,
    corners: [DVec3; 3],
    thickness: f64,
    thickness_voxels: f64,
    to_grid: impl Fn(DVec3) -> DVec3,
) {
    let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
    let len = n.length();
    if len == 0.0 {
        return; // No normal: the GPU draws nothing either.
    }
    let unit = n / len;
    let lean = unit.dot(DVec3::from(MID_SURFACE_LEAN));
    if !is_mid_surface_face(n.to_array()) && lean.abs() > LEAN_EPSILON {
        return;
    }
    let moved = corners.map(|p| to_grid(p - unit * (thickness / 2.0)));
    let certain = lean.abs() > LEAN_EPSILON;
    add_thin_solid_face(out, moved, thickness_voxels / 2.0, certain);
}

/// How close to edge-on to `MID_SURFACE_LEAN` (cosine) a face's f32 normal may decide its
/// selection either way.
const LEAN_EPSILON: f64 = 1e-5;

/// How close to its wrap (in the lattice's units, a 1/q voxel) a sample shift may go either
/// way: f32 slopes times line indices up to 2^11.
const WRAP_EPSILON: f64 = 2e-3;

/// A thin solid's mid-surface face in grid coordinates (`Voxelization::ThinSolid`): voxel
/// (i, j, k) is set when its sample point, the centre moved along the face normal's dominant
/// axis by the line's `sample_shift` for the face's jitter, lies less than
/// `half_thickness` from the face's plane, and the sample's foot on the plane lies in the
/// closed triangle. Ambiguous: the voxels within `DEPTH_EPSILON_VOXELS` of either decision,
/// those whose result depends on a dominant axis within rounding of a tie or on a jitter
/// divisor within rounding of the tolerance (f32 corners and arithmetic on the GPU), and every
/// voxel a face that the GPU may not draw (not `certain`) could set.
fn add_thin_solid_face(
    out: &mut CpuSlicemap,
    corners: [DVec3; 3],
    half_thickness: f64,
    certain: bool,
) {
    let [a, b, c] = corners;
    let normal = (b - a).cross(c - a);
    let len = normal.length();
    if len == 0.0 {
        return;
    }
    let n = normal / len;
    let m = n.abs();
    let eps = DEPTH_EPSILON_VOXELS;
    // The GPU's dominant axis (ties to the lower one), and any other within rounding of it.
    let dominant = if m.x >= m.y && m.x >= m.z {
        0
    } else if m.y >= m.z {
        1
    } else {
        2
    };
    let across = |d: usize| (usize::from(d == 0), if d == 2 { 1 } else { 2 });
    // The dominant axis with its jitter: the GPU's, and every other within rounding (of the
    // axes' tie or of the jitter's tolerance).
    let face_jitter = |d: usize, tolerance: f64| {
        let (u, v) = across(d);
        jitter([-n[u] / n[d], -n[v] / n[d]], tolerance)
    };
    let gpu = (dominant, face_jitter(dominant, JITTER_TOLERANCE));
    let mut choices: Vec<(usize, Jitter)> = (0..3)
        .filter(|&d| m[d] >= m[dominant] - 1e-5)
        .flat_map(|d| [-1e-5, 0.0, 1e-5].map(|e| (d, face_jitter(d, JITTER_TOLERANCE + e))))
        .collect();
    choices.dedup();
    // Whether voxel `voxel`'s sample for dominant axis `d`, jitter `j` and (of the shifts
    // rounding may give) shift `which` is inside (and whether within rounding of the decision).
    let sample = |voxel: [u32; 3], (d, j): (usize, Jitter), which: usize| {
        let (u, v) = across(d);
        let mut p = DVec3::new(voxel[0] as f64, voxel[1] as f64, voxel[2] as f64) + 0.5;
        p[d] += sample_shift(voxel[u], voxel[v], j, WRAP_EPSILON)[which];
        let e = n.dot(p - a);
        let foot = p - n * e;
        let flat = |q: DVec3| DVec2::new(q[u], q[v]);
        let f = flat(foot);
        // The foot's signed distances to the edges' lines, in the projection's units.
        let sides = [(a, b), (b, c), (c, a)].map(|(p, q)| {
            let (p, q) = (flat(p), flat(q));
            cross2(q - p, f - p) / (q - p).length()
        });
        let inside = sides.iter().all(|&x| x >= 0.0) || sides.iter().all(|&x| x <= 0.0);
        let near = (e.abs() - half_thickness).abs() < eps
            || (e.abs() < half_thickness + eps && sides.iter().any(|x| x.abs() < eps));
        (inside && e.abs() < half_thickness, near)
    };
    // Sample points lie within half a voxel of their centres.
    let reach = DVec3::splat(half_thickness + 0.5 + eps);
    let (lo, hi) = (a.min(b).min(c) - reach, a.max(b).max(c) + reach);
    let range = |lo: f64, hi: f64, size: u32| {
        (lo.floor().max(0.0) as i64)..=(hi.floor().min(size as f64 - 1.0) as i64)
    };
    for k in range(lo.z, hi.z, out.slices) {
        for j in range(lo.y, hi.y, out.height) {
            for i in range(lo.x, hi.x, out.width) {
                let voxel = [i as u32, j as u32, k as u32];
                let centre = DVec3::new(i as f64, j as f64, k as f64) + 0.5;
                if n.dot(centre - a).abs() >= reach.x {
                    continue;
                }
                let (set, near) = sample(voxel, gpu, 0);
                let tie = choices
                    .iter()
                    .any(|&c| (0..2).any(|which| sample(voxel, c, which) != (set, near)));
                let idx = out.index(voxel[0], voxel[1], voxel[2]);
                out.filled[idx] |= certain && set;
                if near || tie || (!certain && set) {
                    out.ambiguous[idx] = true;
                }
            }
        }
    }
}

/// One triangle of a surface: every voxel it meets, the column's square closed, the slice
/// half-open. The triangle is clipped to each column's square (as `glsl/voxelize_surface.frag`
/// does in f32); the clipped polygon's depth range [w0, w1] fills slices floor(w0)..=floor(w1).
///
/// Ambiguous: the voxels that the range from the square grown by `DEPTH_EPSILON_VOXELS`, its
/// ends pushed out by as much, reaches and the range from the square shrunk by as much, ends
/// pulled in, does not (f32 corners and clipping may decide those either way).
fn add_surface(out: &mut CpuSlicemap, corners: [DVec3; 3]) {
    let eps = DEPTH_EPSILON_VOXELS;
    let lo = corners[0].min(corners[1]).min(corners[2]);
    let hi = corners[0].max(corners[1]).max(corners[2]);
    let slices = out.slices as i64;
    let slice_range = |w0: f64, w1: f64| {
        (w0.floor().max(0.0) as i64)..=(w1.floor().min(slices as f64 - 1.0) as i64)
    };
    let i0 = ((lo.x - 2.0 * eps).floor().max(0.0)) as u32;
    let i1 = ((hi.x + 2.0 * eps).floor().min(out.width as f64 - 1.0)) as u32;
    let j0 = ((lo.y - 2.0 * eps).floor().max(0.0)) as u32;
    let j1 = ((hi.y + 2.0 * eps).floor().min(out.height as f64 - 1.0)) as u32;
    for j in j0..=j1 {
        for i in i0..=i1 {
            let square = |grow: f64| {
                depth_range_in_square(corners, i as f64 - grow, j as f64 - grow, 1.0 + 2.0 * grow)
            };
            let Some((e0, e1)) = square(eps) else {
                continue;
            };
            let exact = square(0.0);
            let sure = square(-eps).map(|(w0, w1)| (w0 + eps, w1 - eps));
            for k in slice_range(e0 - eps, e1 + eps) {
                let idx = out.index(i, j, k as u32);
                let inside = |r: Option<(f64, f64)>| {
                    r.is_some_and(|(w0, w1)| slice_range(w0, w1).contains(&k))
                };
                out.filled[idx] |= inside(exact);
                if !inside(sure) {
                    out.ambiguous[idx] = true;
                }
            }
        }
    }
}

/// The depth range of the triangle within the closed square [x0, x0 + size] x [y0, y0 + size]
/// of (u, v), or `None` when they do not meet: Sutherland-Hodgman clipping, as on the GPU.
fn depth_range_in_square(corners: [DVec3; 3], x0: f64, y0: f64, size: f64) -> Option<(f64, f64)> {
    if size < 0.0 {
        return None;
    }
    let mut poly: Vec<DVec3> = corners.to_vec();
    for (axis, bound, side) in [
        (0, x0, 1.0),
        (0, x0 + size, -1.0),
        (1, y0, 1.0),
        (1, y0 + size, -1.0),
    ] {
        let mut kept = Vec::with_capacity(poly.len() + 1);
        for k in 0..poly.len() {
            let (s, e) = (poly[k], poly[(k + 1) % poly.len()]);
            let ds = side * (s[axis] - bound);
            let de = side * (e[axis] - bound);
            if ds >= 0.0 {
                kept.push(s);
            }
            if (ds >= 0.0) != (de >= 0.0) {
                kept.push(s.lerp(e, ds / (ds - de)));
            }
        }
        poly = kept;
    }
    let w = poly.iter().map(|p| p.z);
    let w0 = w.clone().fold(f64::INFINITY, f64::min);
    let w1 = w.fold(f64::NEG_INFINITY, f64::max);
    (!poly.is_empty()).then_some((w0, w1))
}

fn add_crossings(columns: &mut [Vec<Crossing>], w: u32, h: u32, a: DVec3, b: DVec3, c: DVec3) {
    let v = [a.truncate(), b.truncate(), c.truncate()];
    let area = cross2(v[1] - v[0], v[2] - v[0]);
    if area.abs() < 1e-12 {
        return; // Edge-on: the rasterizer produces no fragments.
    }
    let lo = v[0].min(v[1]).min(v[2]);
    let hi = v[0].max(v[1]).max(v[2]);
    let i0 = ((lo.x - 0.5 - EDGE_EPSILON_PX).ceil().max(0.0)) as i64;
    let i1 = ((hi.x - 0.5 + EDGE_EPSILON_PX).floor().min(w as f64 - 1.0)) as i64;
    let j0 = ((lo.y - 0.5 - EDGE_EPSILON_PX).ceil().max(0.0)) as i64;
    let j1 = ((hi.y - 0.5 + EDGE_EPSILON_PX).floor().min(h as f64 - 1.0)) as i64;
    // Depth slope per pixel: how far the crossing's depth can move when coverage near an edge
    // goes to the neighbouring triangle.
    let grad = DVec2::new(
        ((b.z - a.z) * (v[2].y - v[0].y) - (c.z - a.z) * (v[1].y - v[0].y)) / area,
        ((c.z - a.z) * (v[1].x - v[0].x) - (b.z - a.z) * (v[2].x - v[0].x)) / area,
    );
    for j in j0..=j1 {
        for i in i0..=i1 {
            let p = DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
            let mut near_edge = false;
            for k in 0..3 {
                let (e, len, _) = oriented_edge(v[k], v[(k + 1) % 3], p, area > 0.0);
                near_edge |= e.abs() < EDGE_EPSILON_PX * len;
            }
            let counts = COVERAGE_SAMPLES.map(|offset| {
                (0..3).all(|k| {
                    let (e, _, owns_ties) =
                        oriented_edge(v[k], v[(k + 1) % 3], p + offset, area > 0.0);
                    e > 0.0 || (e == 0.0 && owns_ties)
                })
            });
            if !counts.contains(&true) {
                continue;
            }
            let wa = cross2(v[1] - p, v[2] - p) / area;
            let wb = cross2(v[2] - p, v[0] - p) / area;
            let depth = wa * a.z + wb * b.z + (1.0 - wa - wb) * c.z;
            let slack = DEPTH_EPSILON_VOXELS
                + if near_edge {
                    2.0 * EDGE_EPSILON_PX * grad.length()
                } else {
                    0.0
                };
            columns[(j as u32 * w + i as u32) as usize].push(Crossing {
                depth,
                counts,
                slack,
            });
        }
    }
}

/// The edge function of edge (a, b) at p, positive inside a triangle of the given orientation,
/// with the edge's length and whether this triangle owns points exactly on the edge.
///
/// Watertight: the value is computed from the edge's endpoints in a canonical order, so the two
/// triangles sharing an edge get exactly opposite values, and exactly one of them owns ties.
fn oriented_edge(a: DVec2, b: DVec2, p: DVec2, ccw: bool) -> (f64, f64, bool) {
    let swapped = (b.x, b.y) < (a.x, a.y);
    let (s, t) = if swapped { (b, a) } else { (a, b) };
    let e = cross2(t - s, p - s);
    // The canonical value is positive inside a counter-clockwise triangle whose edge runs in
    // canonical order; the other cases flip it.
    let negate = swapped == ccw;
    let e = if negate { -e } else { e };
    // Of two triangles on opposite sides of an edge, exactly one negates: it owns the ties.
    (e, (t - s).length(), negate)
}

fn cross2(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}
