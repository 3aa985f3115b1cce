//! Axis-aligned boxes in f64, and the overlap layers of a set of boxes.

use glam::DVec3;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lowest corner.
    pub min: DVec3,
    /// Highest corner.
    pub max: DVec3,
}

impl Aabb {
    /// The box of no points (min +inf, max -inf): the identity of [`Self::union`]; not valid.
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::INFINITY,
        max: DVec3::NEG_INFINITY,
    };

    /// The smallest box around `points` ([`Self::EMPTY`] for none).
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a DVec3>) -> Self {
        points.into_iter().fold(Self::EMPTY, |b, p| Aabb {
            min: b.min.min(*p),
            max: b.max.max(*p),
        })
    }

    /// The smallest box around both boxes.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// True when both corners are finite and `min <= max` on every axis (a flat box is valid).
    pub fn is_valid(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.min.cmple(self.max).all()
    }

    /// True when the boxes share a region of positive volume.
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.cmplt(o.max).all() && o.min.cmplt(self.max).all()
    }

    /// True when the closed boxes share a point: touching faces and flat boxes (a plane's)
    /// count, unlike [`Self::overlaps`].
    pub fn meets(&self, o: &Aabb) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }

    /// The box's centre.
    pub fn centre(&self) -> DVec3 {
        (self.min + self.max) * 0.5
    }

    /// Length of the box's diagonal.
    pub fn diagonal(&self) -> f64 {
        (self.max - self.min).length()
    }

    /// The box around this box's corners under `m` (an affine transform).
    pub fn transformed(&self, m: &glam::DMat4) -> Aabb {
        let corners = (0..8).map(|i| {
            let pick = |bit: u32, a: f64, b: f64| if i & bit != 0 { b } else { a };
            m.transform_point3(DVec3::new(
                pick(1, self.min.x, self.max.x),
                pick(2, self.min.y, self.max.y),
                pick(4, self.min.z, self.max.z),
            ))
        });
        corners.fold(Aabb::EMPTY, |b, p| Aabb {
            min: b.min.min(p),
            max: b.max.max(p),
        })
    }
}

/// Assigns each box an overlap layer: boxes in one layer are pairwise disjoint, so XOR-ing
/// their solids together gives their union. Greedy colouring of the overlap graph in order (box
/// i takes the lowest layer no earlier box it overlaps has); no overlaps at all is one layer.
///
/// The earlier boxes a box can overlap are found through a uniform grid over x and z (cells of
/// the median box's size), so the cost grows with the boxes and their overlaps, not with their
/// pairs; a box spanning many cells (a floor), or one not finite, is tested against every
/// other. (A [`BoxIndex`] does the same for boxes that come and go; this one, built once, keeps
/// its cells in flat lists.)
pub fn overlap_layers(boxes: &[Aabb]) -> Vec<u32> {
    let n = boxes.len();
    let mut layer = vec![0u32; n];
    let grid = CellGrid::over(boxes, 1024);
    // Each cell's boxes as a list threaded through flat arrays (no allocation a cell): the
    // cell's latest entry, and per entry its box and the cell's entry before it.
    const END: u32 = u32::MAX;
    let mut head: Vec<u32> = vec![END; grid.as_ref().map_or(0, |g| g.dims[0] * g.dims[1])];
    let mut entry_box: Vec<u32> = Vec::new();
    let mut entry_next: Vec<u32> = Vec::new();
    let mut large: Vec<usize> = Vec::new();
    // The earlier boxes already gathered for box i (stamped with i + 1).
    let mut stamp = vec![0usize; n];
    let mut candidates: Vec<usize> = Vec::new();
    for i in 0..n {
        let range = grid.as_ref().and_then(|g| g.range(&boxes[i], BINNED_CELLS));
        candidates.clear();
        let mut gather = |j: usize, candidates: &mut Vec<usize>| {
            if stamp[j] != i + 1 {
                stamp[j] = i + 1;
                candidates.push(j);
            }
        };
        match (&grid, range) {
            (Some(g), Some(r)) => {
                for &j in &large {
                    gather(j, &mut candidates);
                }
                for c in g.cells(r) {
                    let mut e = head[c];
                    while e != END {
                        gather(entry_box[e as usize] as usize, &mut candidates);
                        e = entry_next[e as usize];
                    }
                }
            }
            // A large (or non-finite) box: every earlier one.
            _ => (0..i).for_each(|j| gather(j, &mut candidates)),
        }
        layer[i] = lowest_free_layer(
            candidates
                .iter()
                .filter(|&&j| boxes[i].overlaps(&boxes[j]))
                .map(|&j| layer[j]),
        );
        match (&grid, range) {
            (Some(g), Some(r)) => {
                for c in g.cells(r) {
                    entry_box.push(i as u32);
                    entry_next.push(head[c]);
                    head[c] = (entry_box.len() - 1) as u32;
                }
            }
            _ => large.push(i),
        }
    }
    layer
}

/// The lowest layer none of `taken` is.
pub fn lowest_free_layer(taken: impl Iterator<Item = u32>) -> u32 {
    let mut used: Vec<bool> = Vec::new();
    for l in taken {
        let l = l as usize;
        if used.len() <= l {
            used.resize(l + 1, false);
        }
        used[l] = true;
    }
    used.iter().position(|t| !t).unwrap_or(used.len()) as u32
}

/// Items (numbers the caller gives) binned by their boxes in a uniform grid over x and z, as
/// they come and go: which items' boxes may meet a box, at a cost that grows with the items
/// near it rather than with all of them. A box spanning many cells (a floor), or one not
/// finite, is kept apart and is near every box.
#[derive(Default)]
pub struct BoxIndex {
    grid: Option<CellGrid>,
    /// Each cell's items, by cell number.
    cells: Vec<Vec<u32>>,
    large: Vec<u32>,
}

impl BoxIndex {
    /// An empty index whose cells suit boxes like `boxes` (the median one's size); with fewer
    /// than a few dozen finite boxes, no grid: every item is near every box.
    pub fn suited_to(boxes: &[Aabb]) -> Self {
        // At most 512 x 513 cells: a few MiB of empty lists at worst.
        let grid = CellGrid::over(boxes, 512);
        Self {
            cells: vec![Vec::new(); grid.as_ref().map_or(0, |g| g.dims[0] * g.dims[1])],
            grid,
            large: Vec::new(),
        }
    }

    /// Adds `item` with box `b`.
    pub fn insert(&mut self, item: u32, b: &Aabb) {
        match binned(&self.grid, b, BINNED_CELLS) {
            Some((g, r)) => {
                for c in g.cells(r) {
                    self.cells[c].push(item);
                }
            }
            None => self.large.push(item),
        }
    }

    /// Removes `item`, which was inserted with box `b`.
    pub fn remove(&mut self, item: u32, b: &Aabb) {
        let take = |list: &mut Vec<u32>| {
            if let Some(k) = list.iter().position(|&i| i == item) {
                list.swap_remove(k);
            }
        };
        match binned(&self.grid, b, BINNED_CELLS) {
            Some((g, r)) => {
                for c in g.cells(r) {
                    take(&mut self.cells[c]);
                }
            }
            None => take(&mut self.large),
        }
    }

    /// Fills `out` with the items whose boxes may meet `b` (a superset of those that do; each
    /// once, ascending) and returns true; or returns false when `b` is not finite or spans
    /// more than `max_cells` cells, or there is no grid: then every item may.
    pub fn near(&self, b: &Aabb, max_cells: usize, out: &mut Vec<u32>) -> bool {
        out.clear();
        let Some((g, r)) = binned(&self.grid, b, max_cells) else {
            return false;
        };
        out.extend_from_slice(&self.large);
        for c in g.cells(r) {
            out.extend_from_slice(&self.cells[c]);
        }
        out.sort_unstable();
        out.dedup();
        true
    }
}

/// The grid and the cells `b` spans in it, when there is a grid and `b` spans at most
/// `max_cells` of its cells.
fn binned<'g>(
    grid: &'g Option<CellGrid>,
    b: &Aabb,
    max_cells: usize,
) -> Option<(&'g CellGrid, [[usize; 2]; 2])> {
    let g = grid.as_ref()?;
    g.range(b, max_cells).map(|r| (g, r))
}

/// A uniform grid over x and z for [`BoxIndex`]: boxes outside it fall in its border cells.
struct CellGrid {
    origin: [f64; 2],
    cell: f64,
    dims: [usize; 2],
}

/// Cells a box may span and still be binned; wider ones are near every box.
pub const BINNED_CELLS: usize = 64;

impl CellGrid {
    /// The grid for `boxes`, `None` when there are too few finite ones to bother.
    /// At most `side` cells a side.
    fn over(boxes: &[Aabb], side: usize) -> Option<Self> {
        let finite: Vec<&Aabb> = boxes.iter().filter(|b| b.is_valid()).collect();
        if finite.len() < 32 {
            return None;
        }
        let mut sizes: Vec<f64> = finite
            .iter()
            .map(|b| (b.max.x - b.min.x).max(b.max.z - b.min.z))
            .collect();
        sizes.sort_by(f64::total_cmp);
        let all = finite.iter().fold(Aabb::EMPTY, |a, b| a.union(b));
        let extent = (all.max.x - all.min.x).max(all.max.z - all.min.z);
        // The median box's size, at least 1/side of the whole.
        let cell = sizes[sizes.len() / 2].max(extent / side as f64);
        if !(cell.is_finite() && cell > 0.0) {
            return None;
        }
        let dims = [
            (((all.max.x - all.min.x) / cell).floor() as usize + 1).min(side + 1),
            (((all.max.z - all.min.z) / cell).floor() as usize + 1).min(side + 1),
        ];
        Some(Self {
            origin: [all.min.x, all.min.z],
            cell,
            dims,
        })
    }

    /// The cells `b` spans (first and last along x and z), `None` for a box that is not
    /// finite or spans more than `max_cells`.
    fn range(&self, b: &Aabb, max_cells: usize) -> Option<[[usize; 2]; 2]> {
        if !b.is_valid() {
            return None;
        }
        let index = |x: f64, a: usize| {
            (((x - self.origin[a]) / self.cell).floor().max(0.0) as usize).min(self.dims[a] - 1)
        };
        let r = [
            [index(b.min.x, 0), index(b.max.x, 0)],
            [index(b.min.z, 1), index(b.max.z, 1)],
        ];
        let count = (r[0][1] - r[0][0] + 1) * (r[1][1] - r[1][0] + 1);
        (count <= max_cells).then_some(r)
    }

    fn cells(&self, r: [[usize; 2]; 2]) -> impl Iterator<Item = usize> + '_ {
        (r[1][0]..=r[1][1])
            .flat_map(move |z| (r[0][0]..=r[0][1]).map(move |x| z * self.dims[0] + x))
    }
}

#[cfg(test)]
mod overlap_tests {
    use super::*;

    /// The colouring by every pair, which the grid's must equal.
    fn by_pairs(boxes: &[Aabb]) -> Vec<u32> {
        let mut layer = vec![0u32; boxes.len()];
        for i in 0..boxes.len() {
            let taken: Vec<u32> = (0..i)
                .filter(|&j| boxes[i].overlaps(&boxes[j]))
                .map(|j| layer[j])
                .collect();
            layer[i] = (0..).find(|l| !taken.contains(l)).unwrap_or(0);
        }
        layer
    }

    #[test]
    fn the_grid_colours_as_every_pair_does() {
        // A fixed pseudo-random scatter: small boxes, a few large ones, a floor, a box at
        // infinity, touching faces.
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..20 {
            let count = 40 + case * 40;
            let mut boxes = vec![Aabb {
                min: DVec3::new(-60.0, -1.0, -60.0),
                max: DVec3::new(60.0, 0.0, 60.0),
            }];
            for k in 0..count {
                let c = DVec3::new(next() * 100.0 - 50.0, next() * 2.0, next() * 100.0 - 50.0);
                let size = if k % 17 == 0 {
                    20.0
                } else {
                    0.5 + next() * 2.0
                };
                boxes.push(Aabb {
                    min: c,
                    max: c + DVec3::splat(size),
                });
            }
            boxes.push(Aabb {
                min: DVec3::splat(f64::NEG_INFINITY),
                max: DVec3::splat(f64::INFINITY),
            });
            boxes.push(Aabb {
                min: DVec3::new(0.0, 0.0, 0.0),
                max: DVec3::new(1.0, 1.0, 1.0),
            });
            boxes.push(Aabb {
                min: DVec3::new(1.0, 0.0, 0.0),
                max: DVec3::new(2.0, 1.0, 1.0),
            });
            assert_eq!(overlap_layers(&boxes), by_pairs(&boxes), "case {case}");
        }
    }

    /// A fixed pseudo-random sequence in [0, 1).
    fn sequence(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn the_index_finds_every_box_that_meets_a_query_as_boxes_come_and_go() {
        let mut next = sequence(7);
        let random_box = |next: &mut dyn FnMut() -> f64| {
            let c = DVec3::new(next() * 100.0 - 50.0, next() * 2.0, next() * 100.0 - 50.0);
            let size = match (next() * 20.0) as u32 {
                0 => 200.0,
                1 => 15.0,
                _ => 0.2 + next(),
            };
            Aabb {
                min: c,
                max: c + DVec3::new(size, 1.0, size * next()),
            }
        };
        let first: Vec<Aabb> = (0..200).map(|_| random_box(&mut next)).collect();
        let mut index = BoxIndex::suited_to(&first);
        let mut live: Vec<Option<Aabb>> = Vec::new();
        let mut near = Vec::new();
        for step in 0..3000 {
            if next() < 0.6 || live.iter().all(Option::is_none) {
                // Some boxes far outside the grid the index was sized for.
                let mut b = random_box(&mut next);
                if step % 50 == 0 {
                    b.min.x += 1000.0;
                    b.max.x += 1000.0;
                }
                index.insert(live.len() as u32, &b);
                live.push(Some(b));
            } else {
                let k = (next() * live.len() as f64) as usize;
                if let Some(b) = live[k].take() {
                    index.remove(k as u32, &b);
                }
            }
            let q = random_box(&mut next);
            let meeting: Vec<u32> = (0..live.len() as u32)
                .filter(|&k| live[k as usize].is_some_and(|b| b.meets(&q)))
                .collect();
            if index.near(&q, BINNED_CELLS, &mut near) {
                assert!(
                    near.windows(2).all(|w| w[0] < w[1]),
                    "step {step}: not ascending"
                );
                assert!(
                    near.iter().all(|&k| live[k as usize].is_some()),
                    "step {step}: a removed item is near"
                );
                for k in &meeting {
                    assert!(
                        near.contains(k),
                        "step {step}: item {k} meets but is not near"
                    );
                }
            }
        }
        // A box over many cells is answered by "every item".
        let floor = Aabb {
            min: DVec3::new(-60.0, 0.0, -60.0),
            max: DVec3::new(60.0, 1.0, 60.0),
        };
        assert!(!index.near(&floor, BINNED_CELLS, &mut near));
    }
}
