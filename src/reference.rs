//! CPU references, in f64: a solid voxelizer with the GPU's rounding rule (the union of the
//! scene's closed solids), used to check the GPU slicemap bit for bit.

use crate::grid::SliceGrid;
use crate::scene::Scene;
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

/// A triangle crossing a column: its depth, whether it counts (the CPU's own coverage
/// decision, with a watertight fill rule), and the depth range around it within which the GPU
/// may decide a slice either way.
#[derive(Clone, Copy)]
struct Crossing {
    depth: f64,
    counts: bool,
    slack: f64,
}

/// The solid voxelization of `scene` on `grid`: voxel k of column (i, j) is filled when its
/// centre lies inside any object, by the parity of that object's crossings at or before it.
/// Vertices go through the same f32 rounding as the GPU's vertex buffer.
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
    for object in &scene.objects {
        columns.iter_mut().for_each(Vec::clear);
        let local_origin = object.bounds().centre();
        let m = grid.voxel_from_local(local_origin);
        let to_grid = |p: DVec3| {
            let l = p - local_origin;
            let l32 = DVec3::new(l.x as f32 as f64, l.y as f32 as f64, l.z as f32 as f64);
            m.transform_point3(l32)
        };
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
                let mut inside = false;
                for k in 0..slices {
                    let centre = k as f64 + 0.5;
                    while next < col.len() && col[next].depth <= centre {
                        inside ^= col[next].counts;
                        next += 1;
                    }
                    let idx = out.index(i, j, k);
                    out.filled[idx] |= inside;
                    if col.iter().any(|x| (x.depth - centre).abs() < x.slack) {
                        out.ambiguous[idx] = true;
                    }
                }
            }
        }
    }
    out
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
            let mut covered = true;
            let mut near_edge = false;
            for k in 0..3 {
                let (e, len, owns_ties) = oriented_edge(v[k], v[(k + 1) % 3], p, area > 0.0);
                covered &= e > 0.0 || (e == 0.0 && owns_ties);
                near_edge |= e.abs() < EDGE_EPSILON_PX * len;
            }
            if !covered && !near_edge {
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
                counts: covered,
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
