//! CPU references, in f64: a solid voxelizer with the GPU's rounding rule (the union of the
//! scene's closed solids), used to check the GPU slicemap bit for bit.

use crate::grid::SliceGrid;
use crate::scene::Scene;
use glam::{DVec2, DVec3};

/// A voxelization on the CPU. Voxel (i, j, k) is at index (k * height + j) * width + i.
pub struct CpuSlicemap {
    pub width: u32,
    pub height: u32,
    pub slices: u32,
    pub filled: Vec<bool>,
    /// Voxels the GPU may legitimately get either way: a slice centre within float rounding
    /// of a surface, or a column centre within rasterizer precision of a triangle edge.
    pub ambiguous: Vec<bool>,
}

impl CpuSlicemap {
    pub fn index(&self, i: u32, j: u32, k: u32) -> usize {
        ((k * self.height + j) * self.width + i) as usize
    }
}

/// How close (in pixels) a column centre may come to a triangle edge before the rasterizer's
/// fixed-point snapping (8 subpixel bits on llvmpipe) could decide coverage either way.
const EDGE_EPSILON_PX: f64 = 0.01;
/// How close (in voxels) a surface may come to a slice centre before f32 interpolation could
/// round either way; steep triangles add their slope times the edge epsilon.
const DEPTH_EPSILON_VOXELS: f64 = 2e-3;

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
    // Crossings per column for one object: (depth, ambiguous).
    let mut columns: Vec<Vec<(f64, bool, f64)>> = vec![Vec::new(); (w * h) as usize];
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
                col.sort_by(|x, y| x.0.total_cmp(&y.0));
                let mut next = 0;
                let mut inside = false;
                for k in 0..slices {
                    let centre = k as f64 + 0.5;
                    while next < col.len() && col[next].0 <= centre {
                        inside = !inside;
                        next += 1;
                    }
                    let idx = out.index(i, j, k);
                    out.filled[idx] |= inside;
                    // Near a crossing, or after an edge-ambiguous one (its parity flip may
                    // or may not have happened on the GPU).
                    if col.iter().any(|&(d, edge_ambiguous, slack)| {
                        (d - centre).abs() < slack || (edge_ambiguous && d <= centre + slack)
                    }) {
                        out.ambiguous[idx] = true;
                    }
                }
            }
        }
    }
    out
}

fn add_crossings(
    columns: &mut [Vec<(f64, bool, f64)>],
    w: u32,
    h: u32,
    a: DVec3,
    b: DVec3,
    c: DVec3,
) {
    let (a2, b2, c2) = (a.truncate(), b.truncate(), c.truncate());
    let area = cross2(b2 - a2, c2 - a2);
    if area.abs() < 1e-12 {
        return; // Edge-on: the rasterizer produces no fragments.
    }
    let lo = a2.min(b2).min(c2);
    let hi = a2.max(b2).max(c2);
    let i0 = ((lo.x - 0.5 - EDGE_EPSILON_PX).ceil().max(0.0)) as i64;
    let i1 = ((hi.x - 0.5 + EDGE_EPSILON_PX).floor().min(w as f64 - 1.0)) as i64;
    let j0 = ((lo.y - 0.5 - EDGE_EPSILON_PX).ceil().max(0.0)) as i64;
    let j1 = ((hi.y - 0.5 + EDGE_EPSILON_PX).floor().min(h as f64 - 1.0)) as i64;
    // Depth slope per pixel, for the interpolation slack.
    let grad = DVec2::new(
        ((b.z - a.z) * (c2.y - a2.y) - (c.z - a.z) * (b2.y - a2.y)) / area,
        ((c.z - a.z) * (b2.x - a2.x) - (b.z - a.z) * (c2.x - a2.x)) / area,
    );
    let slack = DEPTH_EPSILON_VOXELS + grad.length() * EDGE_EPSILON_PX;
    for j in j0..=j1 {
        for i in i0..=i1 {
            let p = DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
            let e = [edge(a2, b2, p), edge(b2, c2, p), edge(c2, a2, p)];
            let near_edge = e.iter().any(|d| d.abs() < EDGE_EPSILON_PX);
            let inside = e.iter().all(|&d| d * area.signum() >= 0.0);
            if !inside && !near_edge {
                continue;
            }
            let wa = cross2(b2 - p, c2 - p) / area;
            let wb = cross2(c2 - p, a2 - p) / area;
            let depth = wa * a.z + wb * b.z + (1.0 - wa - wb) * c.z;
            if inside || near_edge {
                // A near-edge column counts as covered but ambiguous: parity after it is unsure.
                columns[(j as u32 * w + i as u32) as usize].push((depth, near_edge, slack));
            }
        }
    }
}

fn cross2(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Signed distance of `p` from the line through `a` and `b`.
fn edge(a: DVec2, b: DVec2, p: DVec2) -> f64 {
    cross2(b - a, p - a) / (b - a).length()
}
