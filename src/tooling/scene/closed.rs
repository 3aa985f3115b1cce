//! Open-mesh detection: does XOR parity fill a triangle mesh correctly?
//!
//! A column crosses a mesh an even number of times exactly when every edge of the mesh is
//! shared by an even number of triangles (each crossing of a boundary edge is unmatched). The
//! check is done on positions, not indices (OBJ files duplicate vertices per normal or texture
//! coordinate), after splitting unmatched edges at the vertices lying on them, so that a
//! T-junction (one long edge against two short ones) counts as closed.

use glam::DVec3;
use std::collections::HashMap;

/// Beyond this many unmatched edges the mesh is plainly open; T-junction splitting (quadratic in
/// their number) is skipped.
const MAX_UNMATCHED_FOR_SPLITTING: usize = 4096;
/// A vertex lies on an edge when its distance from the edge's line is within this fraction of
/// the edge's length (files store a handful of digits).
const ON_EDGE_RELATIVE: f64 = 1e-6;

pub(crate) fn is_closed(positions: &[DVec3], triangles: &[[u32; 3]]) -> bool {
    // Weld by exact position: the same point written twice is one vertex.
    let mut ids: HashMap<[u64; 3], u32> = HashMap::new();
    let welded: Vec<u32> = positions
        .iter()
        .map(|p| {
            let next = ids.len() as u32;
            *ids.entry(p.to_array().map(f64::to_bits)).or_insert(next)
        })
        .collect();
    let tri_ids = |t: &[u32; 3]| t.map(|i| welded[i as usize]);

    // Faces present an even number of times cancel under XOR: a mesh made only of such pairs
    // (a double-sided sheet) has no volume to fill, and must be drawn as a surface.
    let mut faces: HashMap<[u32; 3], u32> = HashMap::new();
    for t in triangles {
        let mut f = tri_ids(t);
        f.sort_unstable();
        if f[0] != f[1] && f[1] != f[2] {
            *faces.entry(f).or_default() ^= 1;
        }
    }
    if !faces.values().any(|&odd| odd == 1) {
        return false;
    }

    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in triangles {
        let t = tri_ids(t);
        for k in 0..3 {
            toggle(&mut edges, t[k], t[(k + 1) % 3]);
        }
    }
    let unmatched: Vec<(u32, u32)> = edges
        .into_iter()
        .filter(|&(_, odd)| odd == 1)
        .map(|(e, _)| e)
        .collect();
    if unmatched.is_empty() {
        return true;
    }
    if unmatched.len() > MAX_UNMATCHED_FOR_SPLITTING {
        return false;
    }

    // T-junctions: split each unmatched edge at the unmatched edges' endpoints lying on it,
    // then count the pieces again.
    let mut point_of = vec![DVec3::ZERO; ids.len()];
    for (p, &id) in positions.iter().zip(&welded) {
        point_of[id as usize] = *p;
    }
    let mut endpoints: Vec<u32> = unmatched.iter().flat_map(|&(a, b)| [a, b]).collect();
    endpoints.sort_unstable();
    endpoints.dedup();
    let mut pieces: HashMap<(u32, u32), u32> = HashMap::new();
    for &(a, b) in &unmatched {
        let (pa, pb) = (point_of[a as usize], point_of[b as usize]);
        let d = pb - pa;
        let len2 = d.length_squared();
        let mut inner: Vec<(f64, u32)> = endpoints
            .iter()
            .filter(|&&r| r != a && r != b)
            .filter_map(|&r| {
                let pr = point_of[r as usize] - pa;
                let t = pr.dot(d) / len2;
                let off_line = pr.cross(d).length_squared() / len2;
                (t > 0.0 && t < 1.0 && off_line <= ON_EDGE_RELATIVE.powi(2) * len2)
                    .then_some((t, r))
            })
            .collect();
        inner.sort_by(|x, y| x.0.total_cmp(&y.0));
        let chain: Vec<u32> = std::iter::once(a)
            .chain(inner.into_iter().map(|(_, r)| r))
            .chain(std::iter::once(b))
            .collect();
        for w in chain.windows(2) {
            toggle(&mut pieces, w[0], w[1]);
        }
    }
    pieces.values().all(|&odd| odd == 0)
}

/// Flips the parity of undirected edge (a, b); zero-length edges (degenerate triangles) do not
/// count.
fn toggle(edges: &mut HashMap<(u32, u32), u32>, a: u32, b: u32) {
    if a != b {
        *edges.entry((a.min(b), a.max(b))).or_default() ^= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tooling::scene::{cuboid, torus, uv_sphere};

    #[test]
    fn built_in_solids_are_closed() {
        for o in [
            cuboid("b", DVec3::ZERO, DVec3::ONE),
            uv_sphere("s", DVec3::ZERO, 1.0, 16, 8),
            torus("t", DVec3::ZERO, 1.0, 0.3, 16, 8),
        ] {
            assert!(is_closed(&o.positions, &o.triangles), "{}", o.name);
        }
    }

    #[test]
    fn a_box_without_its_lid_is_open_and_unwelded_copies_still_close() {
        let b = cuboid("b", DVec3::ZERO, DVec3::ONE);
        assert!(!is_closed(&b.positions, &b.triangles[..10]));
        // Every triangle with its own three vertices, as OBJ files with per-face normals give.
        let positions: Vec<DVec3> = (0..b.triangles.len()).flat_map(|t| b.triangle(t)).collect();
        let triangles: Vec<[u32; 3]> = (0..b.triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        assert!(is_closed(&positions, &triangles));
        assert!(!is_closed(&positions, &triangles[1..]));
    }

    #[test]
    fn t_junctions_and_degenerate_triangles_keep_a_box_closed() {
        let mut b = cuboid("b", DVec3::ZERO, DVec3::ONE);
        // Split the top face's triangle (0, 4, 6) at the midpoint of its edge 0-6... by
        // replacing it with two triangles meeting the neighbour's long edge at a T.
        let m = b.positions.len() as u32;
        b.positions.push((b.positions[0] + b.positions[6]) * 0.5);
        let t = b.triangles.iter().position(|t| *t == [0, 4, 6]).unwrap();
        b.triangles.swap_remove(t);
        b.triangles.extend([[0, 4, m], [m, 4, 6]]);
        assert!(is_closed(&b.positions, &b.triangles), "T-junction");
        b.triangles.push([1, 1, 1]);
        b.triangles.push([2, m, 2]);
        assert!(
            is_closed(&b.positions, &b.triangles),
            "degenerate triangles"
        );
        b.triangles.push([0, 1, 2]);
        assert!(!is_closed(&b.positions, &b.triangles), "one stray face");
    }

    #[test]
    fn a_double_sided_sheet_is_a_surface() {
        let positions = vec![DVec3::ZERO, DVec3::X, DVec3::Z, DVec3::new(1.0, 0.0, 1.0)];
        let sheet = vec![[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]];
        assert!(!is_closed(&positions, &sheet));
    }
}
