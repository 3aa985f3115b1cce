//! Camera-centred cascades of slicemap levels for scenes one grid cannot hold.
//!
//! A [`Cascade`] is a stack of levels of the same dimensions, the voxel of level l being
//! (R / K) 2^l, all on one lattice anchored where the single grid of the scene would start, so
//! that level 0 voxelizes exactly the voxels the single grid would. Level 0, like the single
//! grid, is moved back by less than a voxel to put its faces on the [`LatticePlanes`]; the
//! coarser levels keep the lattice as it is (their faces on the same planes made the city's
//! aerial views worse: docs/cascades.md). Each level is a window of
//! that lattice ([`Placement`]) that follows the camera along u and v in steps of
//! [`SCROLL_STEP`] voxels.
//!
//! # Toroidal storage
//! Lattice column g of a level is stored at column g mod n of its images (n the level's raster
//! size), so that a window that moves keeps every column it still covers where it is: only the
//! newly uncovered band is voxelized ([`Cascade::band`]). A rectangle of lattice columns maps to
//! at most four rectangles of storage ([`Cascade::pieces`]), each drawn with its own transform,
//! the lattice origin of its tile: the same column always gets the same transform, so a band
//! voxelized after a scroll is bit-identical to the same columns voxelized from scratch.
//! Windows start on multiples of [`SCROLL_STEP`] (and n is one too), so every brick of the
//! repacked layout holds whole lattice bricks and the AO pass wraps brick indices only.
//!
//! # The depth axis
//! The scene's thinnest axis (up, for a level on the ground) is every level's depth `w`: the
//! usual motion, across the ground, scrolls along u and v only; the XOR fill along w is
//! unaffected. A level whose slices cover the scene's whole w extent never moves along w; one
//! that does not is centred on the camera along w and re-centred, a full re-voxelization of that
//! level, when the camera leaves the middle half of its slices.
//!
//! # Sizing
//! All slicemap memory (every slot's slabs and repacked slicemap, the static slabs and the
//! overlap scratch, of every level) stays within [`CascadeDesc::budget_bytes`].

use crate::bounds::Aabb;
use crate::desc::{CascadeDesc, SlicemapLayout, MAX_LEVELS};
use crate::error::{Error, Result};
use crate::grid::{GridLimits, LatticePlanes, SliceGrid, MAX_SLICES};
use crate::passes::view_range::{
    LevelBins, LevelCells, LevelSeen, CELLS, CELLS_PER_WINDOW, MAX_BINS,
};
use glam::{DMat4, DVec3};

/// Windows move, and rasters are sized, in steps of this many voxels (a multiple of every brick
/// layout's columns).
pub const SCROLL_STEP: i64 = 8;
/// Along w, a level keeps its place while it is worth at least this share of what the best
/// place would be (a re-placement re-voxelizes the whole level).
pub const KEEP_SHARE: f64 = 0.9;
/// Across w, a level leaves the camera's own columns for those holding the most of what the
/// view saw only where its own hold less than this share of that.
pub const MOVE_SHARE: f64 = 0.8;
/// Along w, a level's place counts what it holds this many times over when it holds the
/// lowest of what is seen: it holds the lowest unless a place higher up holds more than this
/// many times as much. Contact creases, where resolution matters, sit at the bottom of what
/// rests on the ground; the upper walls and roofs are mostly open surfaces that any level
/// shades alike.
pub const HIGHER_UP_FACTOR: f64 = 8.0;
/// The share of the pixels seen along w below the run a level calls the lowest (stray pixels
/// below the ground do not anchor it).
const LOWEST_QUANTILE: f64 = 0.01;
/// Slices a cascade level has at most. Fewer slices buy raster, so that the finer levels reach
/// further across the ground, where the contact creases lie; what stands higher (walls, roofs)
/// is mostly open surface that a coarser level shades alike. 96 (12 units of level 0 at R 0.5)
/// measured better than 256 and 128 on the city's aerial views and no worse at street level
/// (docs/cascades.md).
const MAX_CASCADE_SLICES: u32 = 96;
/// The most level-0 voxels a cascaded scene may span along an axis: voxel coordinates stay
/// exact in f32 (2^24), as the shaders compute them.
const MAX_SCENE_VOXELS: f64 = 16_777_216.0;
/// The finest voxels per R a cascade's coarsest level may have: below it the sphere is a
/// fraction of a voxel.
const MIN_LEVEL_VOXELS_PER_RADIUS: f64 = 0.5;

/// Where a level's window lies: the lattice index (along u, v, w) of its first voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Placement {
    /// Lattice index of the window's corner, along u, v and w.
    pub start: [i64; 3],
}

/// A rectangle of one level's lattice columns, along u and v: `[min, max)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ColumnRect {
    /// First column along u and v.
    pub min: [i64; 2],
    /// One past the last column along u and v.
    pub max: [i64; 2],
}

impl ColumnRect {
    fn is_empty(&self) -> bool {
        self.min[0] >= self.max[0] || self.min[1] >= self.max[1]
    }
}

/// A rectangle of storage and the transform that draws its lattice columns there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// The lattice columns the piece holds.
    pub columns: ColumnRect,
    /// Storage columns: offset and size in the level's raster.
    pub offset: [u32; 2],
    /// Storage columns along u and v.
    pub extent: [u32; 2],
    /// World to the storage's (u, v, w) voxel coordinates, in f64.
    pub voxel_from_world: DMat4,
}

/// The levels of a scene's slicemap: one fixed grid, or camera-centred cascades (see
/// docs/cascades.md).
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    /// World position of level 0's lattice index (0, 0, 0) (u, v, w mapped to world axes by
    /// `depth_axis`): the lattice's, moved back by less than a voxel to put a face on each of
    /// the lattice planes.
    anchor0: DVec3,
    /// The same for the coarser levels: the lattice's.
    anchor: DVec3,
    depth_axis: usize,
    /// Voxel edge of level 0; level l's is `voxel0 * 2^l`.
    voxel0: f64,
    /// Raster (u, v) and slices of every level.
    dims: [u32; 3],
    levels: u32,
    /// The scene's box padded by R: the range windows are kept within.
    scene: Aabb,
    /// True for cascades; false for the single fixed grid.
    scrolls: bool,
}

impl Cascade {
    /// The levels for a scene of `bounds` at `radius` and `voxels_per_radius` within `desc`'s
    /// budget, with `slots` frame slots and `layout`'s repacked slicemap: the single grid of
    /// [`SliceGrid::fit_through`] `planes` when it fits the budget (and no level count is
    /// forced), else camera-centred levels, level 0 with a face on each of `planes`.
    ///
    /// # Errors
    /// What [`SliceGrid::fit`] returns for bad arguments; [`Error::InvalidArgument`] for a level
    /// count outside 1 to [`MAX_LEVELS`]; [`Error::Grid`] when not even one level fits the
    /// budget (naming the smallest budget that works).
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        bounds: &Aabb,
        radius: f64,
        voxels_per_radius: f64,
        planes: &LatticePlanes,
        desc: &CascadeDesc,
        slots: usize,
        layout: SlicemapLayout,
        limits: GridLimits,
    ) -> Result<Self> {
        if let Some(l) = desc.levels {
            if !(1..=MAX_LEVELS).contains(&l) {
                return Err(Error::InvalidArgument(format!(
                    "levels must be 1 to {MAX_LEVELS}, got {l}"
                )));
            }
        }
        let lattice = SliceGrid::lattice(bounds, radius, voxels_per_radius)?;
        let scene = Aabb {
            min: bounds.min - DVec3::splat(radius),
            max: bounds.max + DVec3::splat(radius),
        };
        if desc.levels.is_none() {
            if let Ok(grid) =
                SliceGrid::fit_through(bounds, radius, voxels_per_radius, limits, planes)
            {
                if level_bytes(&grid, slots, layout) <= desc.budget_bytes {
                    let [u, v, w] = grid.axes();
                    return Ok(Self {
                        anchor0: grid.origin,
                        anchor: grid.origin,
                        depth_axis: grid.depth_axis,
                        voxel0: grid.voxel,
                        dims: [grid.dims[u], grid.dims[v], grid.dims[w]],
                        levels: 1,
                        scene,
                        scrolls: false,
                    });
                }
            }
        }
        let voxel0 = lattice.voxel;
        let [ua, va, wa] = lattice.axes();
        let extent = scene.max - scene.min;
        if extent.max_element() / voxel0 > MAX_SCENE_VOXELS {
            let r_min = extent.max_element() / MAX_SCENE_VOXELS * voxels_per_radius;
            return Err(Error::Grid(format!(
                "radius {radius} makes the scene {:.3e} voxels across, more than the {MAX_SCENE_VOXELS:.0} whose coordinates f32 holds exactly; the smallest radius that fits is {:.3e}",
                extent.max_element() / voxel0,
                r_min * 1.001
            )));
        }
        let cover = |a: usize, voxel: f64| (extent[a] / voxel).ceil().max(1.0) as u32;
        // Slices: the scene's w extent at level 0, within the cap.
        let slices = round_up(cover(wa, voxel0), 16).min(MAX_CASCADE_SLICES);
        let max_levels = (voxels_per_radius / MIN_LEVEL_VOXELS_PER_RADIUS)
            .log2()
            .floor()
            .max(0.0) as u32
            + 1;
        let max_levels = max_levels.min(MAX_LEVELS);
        // The raster level 0 needs to hold the whole scene: more is never useful.
        let full = round_up(cover(ua, voxel0).max(cover(va, voxel0)), SCROLL_STEP as u32);
        let smallest = smallest_raster(voxels_per_radius);
        let raster_for = |levels: u32| -> u32 {
            // The largest multiple of the step whose levels fit the budget.
            let mut n = limits.max_raster / SCROLL_STEP as u32 * SCROLL_STEP as u32;
            n = n.min(full.max(smallest));
            while n >= smallest {
                let g = level_grid(voxel0, [n, n, slices], lattice.depth_axis);
                if level_bytes(&g, slots, layout) * levels as u64 <= desc.budget_bytes {
                    return n;
                }
                n -= SCROLL_STEP as u32;
            }
            0
        };
        let levels = match desc.levels {
            Some(l) => l,
            None => {
                // As many as cover the scene, within the cap.
                let mut l = 1;
                while l < max_levels {
                    let n = raster_for(l);
                    let reach = n as f64 * voxel0 * (1u64 << (l - 1)) as f64;
                    if n == 0 || reach >= extent[ua].max(extent[va]) {
                        break;
                    }
                    l += 1;
                }
                l
            }
        };
        let n = raster_for(levels);
        if n == 0 {
            let g = level_grid(voxel0, [smallest, smallest, slices], lattice.depth_axis);
            let need = level_bytes(&g, slots, layout) * levels as u64;
            return Err(Error::Grid(format!(
                "a slicemap budget of {} MiB cannot hold {levels} level(s) of {smallest}x{smallest}x{slices} voxels at voxel {voxel0}; the smallest budget that works is {} MiB (or use a larger radius)",
                desc.budget_bytes as f64 / (1u64 << 20) as f64,
                need.div_ceil(1 << 20)
            )));
        }
        Ok(Self {
            anchor0: lattice.through(planes).origin,
            anchor: lattice.origin,
            depth_axis: lattice.depth_axis,
            voxel0,
            dims: [n, n, slices],
            levels,
            scene,
            scrolls: true,
        })
    }

    /// World position of `level`'s lattice index (0, 0, 0).
    fn anchor(&self, level: u32) -> DVec3 {
        if level == 0 {
            self.anchor0
        } else {
            self.anchor
        }
    }

    /// Where the coarser levels' lattice lies from level 0's, in level 0's voxels along u, v and
    /// w: level l's lattice coordinates are (p + this) / 2^l for p in level 0's.
    pub(crate) fn coarse_offset(&self) -> DVec3 {
        self.level_shape(0).permute(self.anchor0 - self.anchor) / self.voxel0
    }

    /// Number of levels (1 for a single grid).
    pub fn levels(&self) -> u32 {
        self.levels
    }

    /// True for camera-centred cascades, false for the single fixed grid.
    pub fn scrolls(&self) -> bool {
        self.scrolls
    }

    /// Voxel edge of `level`.
    pub fn voxel(&self, level: u32) -> f64 {
        self.voxel0 * (1u64 << level) as f64
    }

    /// The world axes of (u, v, w).
    fn axes(&self) -> [usize; 3] {
        let w = self.depth_axis;
        [(w + 1) % 3, (w + 2) % 3, w]
    }

    /// Raster (u, v) and slices of each level.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// A grid of one level's dimensions (at its origin): what the passes are built for.
    pub fn level_shape(&self, level: u32) -> SliceGrid {
        let mut grid = level_grid(self.voxel(level), self.dims, self.depth_axis);
        grid.origin = self.anchor(level);
        grid
    }

    /// The lattice indices of `level` along axis `i` (0, 1: u, v; 2: w) that the scene spans,
    /// on multiples of the axis's step.
    fn lattice_range(&self, level: u32, i: usize) -> (i64, i64) {
        let voxel = self.voxel(level);
        let a = self.axes()[i];
        let step = if i == 2 { 1 } else { SCROLL_STEP };
        let to_index = |x: f64| (x - self.anchor(level)[a]) / voxel;
        (
            floor_to(to_index(self.scene.min[a]).floor() as i64, step),
            ceil_to(to_index(self.scene.max[a]).ceil() as i64, step),
        )
    }

    /// Where `level`'s bins of what a frame sees lie along w: from the scene's first index,
    /// 8 voxels a bin, or a power of two more where the scene spans over
    /// [`MAX_BINS`](crate::passes::view_range::MAX_BINS) of them.
    pub(crate) fn bins(&self, level: u32) -> LevelBins {
        let (lo, hi) = self.lattice_range(level, 2);
        let mut log2 = 3;
        while (hi - lo) >> log2 >= MAX_BINS as i64 {
            log2 += 1;
        }
        LevelBins { base: lo, log2 }
    }

    /// Where `level`'s cells of what a frame sees lie across w: a [`CELLS`] x [`CELLS`] grid
    /// of cells [`CELLS_PER_WINDOW`] to a window's side, centred on `camera` (world).
    pub(crate) fn cells(&self, level: u32, camera: DVec3) -> LevelCells {
        let voxel = self.voxel(level);
        let axes = self.axes();
        let mut origin = [0i64; 2];
        let mut size = [0i64; 2];
        for i in 0..2 {
            size[i] = (self.dims[i] as i64 / CELLS_PER_WINDOW as i64).max(1);
            let cam = (camera[axes[i]] - self.anchor(level)[axes[i]]) / voxel;
            let cam = if cam.is_finite() {
                cam.round() as i64
            } else {
                0
            };
            origin[i] = cam - size[i] * (CELLS as i64 / 2);
        }
        LevelCells { origin, size }
    }

    /// The pixels of `seen`'s cells that a window of `level` at columns `start` holds with
    /// `reach` voxels to spare on every side.
    fn held_cells(&self, seen: &LevelSeen, reach: i64, start: [i64; 2]) -> u64 {
        let n = [self.dims[0] as i64, self.dims[1] as i64];
        let inside = |i: usize, k: usize| {
            let c = seen.at.origin[i] + k as i64 * seen.at.size[i];
            start[i] + reach <= c && c + seen.at.size[i] <= start[i] + n[i] - reach
        };
        let side = CELLS as usize;
        (0..side)
            .filter(|&y| inside(1, y))
            .flat_map(|y| {
                (0..side)
                    .filter(move |&x| inside(0, x))
                    .map(move |x| y * side + x)
            })
            .map(|i| seen.cells[i] as u64)
            .sum()
    }

    /// The columns (u, v) where a window of `level` holds the most of `seen`'s cells with
    /// `reach` voxels to spare; of equal counts, the one nearest `preferred`. `None` when no
    /// cell saw anything.
    fn best_columns(&self, seen: &LevelSeen, reach: i64, preferred: [i64; 2]) -> Option<[i64; 2]> {
        if seen.cells.iter().all(|c| *c == 0) {
            return None;
        }
        let side = CELLS as usize;
        // Summed-area table of the cells.
        let mut sum = vec![0u64; (side + 1) * (side + 1)];
        for y in 0..side {
            for x in 0..side {
                sum[(y + 1) * (side + 1) + x + 1] = seen.cells[y * side + x] as u64
                    + sum[y * (side + 1) + x + 1]
                    + sum[(y + 1) * (side + 1) + x]
                    - sum[y * (side + 1) + x];
            }
        }
        let rect = |x0: usize, y0: usize, x1: usize, y1: usize| {
            sum[y1 * (side + 1) + x1] + sum[y0 * (side + 1) + x0]
                - sum[y0 * (side + 1) + x1]
                - sum[y1 * (side + 1) + x0]
        };
        let w = CELLS_PER_WINDOW as usize;
        let margin = |i: usize| ((reach + seen.at.size[i] - 1) / seen.at.size[i]) as usize;
        let (mx, my) = (margin(0).min(w / 2), margin(1).min(w / 2));
        let mut best: Option<(u64, i64, [i64; 2])> = None;
        for y in 0..=side - w {
            for x in 0..=side - w {
                let count = rect(x + mx, y + my, x + w - mx, y + w - my);
                let start = [
                    seen.at.origin[0] + x as i64 * seen.at.size[0],
                    seen.at.origin[1] + y as i64 * seen.at.size[1],
                ];
                let off = (start[0] - preferred[0]).abs() + (start[1] - preferred[1]).abs();
                let better = match best {
                    None => true,
                    Some((c, o, _)) => count > c || (count == c && off < o),
                };
                if better {
                    best = Some((count, off, start));
                }
            }
        }
        best.map(|(_, _, s)| s)
    }

    /// The world range along the depth axis of what a frame saw at `level` (pixels per bin of
    /// [`Self::bins`]): from the lowest bin seen to the top of the highest; `None` when nothing
    /// was seen.
    pub(crate) fn seen_world_range(&self, level: u32, seen: &[u32]) -> Option<(f64, f64)> {
        let bins = self.bins(level);
        let first = seen.iter().position(|c| *c > 0)? as i64;
        let last = seen.iter().rposition(|c| *c > 0)? as i64;
        let w = self.depth_axis;
        let at = |i: i64| {
            self.anchor(level)[w] + (bins.base + (i << bins.log2)) as f64 * self.voxel(level)
        };
        Some((at(first), at(last + 1)))
    }

    /// What `level`'s slices from `start` on are worth for what a frame saw there (pixels per
    /// bin of [`Self::bins`]): the pixels they hold with `reach` voxels to spare on both sides,
    /// [`HIGHER_UP_FACTOR`] times over when they hold the lowest of it (`lowest`, from
    /// [`lowest_bin`]).
    fn worth(
        &self,
        level: u32,
        seen: &[u32],
        lowest: Option<usize>,
        reach: i64,
        start: i64,
    ) -> f64 {
        let bins = self.bins(level);
        let size = 1i64 << bins.log2;
        // A side past the scene's bounds needs no room: nothing lies beyond it (the w bits of
        // `open_sides`; u and v do not matter here).
        let open = self.open_sides(
            level,
            Placement {
                start: [0, 0, start],
            },
        );
        let end = start + self.dims[2] as i64;
        let lo = if open & (1 << 2) != 0 {
            start
        } else {
            start + reach
        };
        let hi = if open & (8 << 2) != 0 {
            end
        } else {
            end - reach
        };
        let held = |i: usize| {
            let b = bins.base + i as i64 * size;
            lo <= b && b + size <= hi
        };
        let pixels: u64 = (0..seen.len())
            .filter(|&i| held(i))
            .map(|i| seen[i] as u64)
            .sum();
        match lowest {
            Some(i) if held(i) => HIGHER_UP_FACTOR * pixels as f64,
            _ => pixels as f64,
        }
    }

    /// Where along w `level`'s slices are worth the most for what a frame saw there (see
    /// [`Self::worth`]), each run of bins that fits between the margins tried centred in them;
    /// of equal worth, the one nearest `camera_w` (the eye's w index). `None` when nothing was
    /// seen.
    fn best_start(&self, level: u32, seen: &[u32], reach: i64, camera_w: f64) -> Option<i64> {
        let bins = self.bins(level);
        let size = 1i64 << bins.log2;
        let n = self.dims[2] as i64;
        let last = seen.iter().rposition(|c| *c > 0)?;
        let first = seen.iter().position(|c| *c > 0)?;
        // Whole bins that fit between the margins (at least one).
        let run = ((n - 2 * reach) / size).max(1) as usize;
        let lowest = lowest_bin(seen);
        let mut best: Option<(f64, f64, i64)> = None;
        for i in first.saturating_sub(run - 1)..=last {
            let run_lo = bins.base + i as i64 * size;
            let start = floor_to(run_lo - (n - run as i64 * size) / 2, SCROLL_STEP);
            let worth = self.worth(level, seen, lowest, reach, start);
            let off = (start as f64 + n as f64 / 2.0 - camera_w).abs();
            let better = match best {
                None => true,
                Some((w, o, _)) => worth > w || (worth == w && off < o),
            };
            if better {
                best = Some((worth, off, start));
            }
        }
        best.map(|(_, _, start)| start)
    }

    /// Where `level`'s window lies with the camera at `camera` (world), given where it lay
    /// (`previous`, for the hysteresis along w) and what an earlier frame saw there (`seen`:
    /// the pixels per bin of [`Self::bins`], and the reach in voxels a surface needs around
    /// it). A single grid never moves.
    ///
    /// Along w, a level that cannot hold the scene's extent holds the most of what was seen,
    /// and keeps its place while it holds at least [`KEEP_SHARE`] of that; without anything
    /// seen it follows the camera, re-centred when the camera leaves its middle half.
    pub(crate) fn place(
        &self,
        level: u32,
        camera: DVec3,
        previous: Option<Placement>,
        seen: Option<(&LevelSeen, i64)>,
    ) -> Placement {
        if !self.scrolls {
            return Placement { start: [0; 3] };
        }
        let voxel = self.voxel(level);
        let axes = self.axes();
        let mut start = [0i64; 3];
        // Across w, over what was seen: the columns holding the most of it where they hold
        // clearly more than the camera's own (centred, led along the view) would, kept while
        // the previous ones hold nearly as much.
        // The camera's lattice index along axis i, and the start of a window centred on it
        // (the scene's first index for a camera that is not finite).
        let centred = |i: usize| {
            let cam = (camera[axes[i]] - self.anchor(level)[axes[i]]) / voxel;
            let start = if cam.is_finite() {
                (cam - self.dims[i] as f64 / 2.0).round() as i64
            } else {
                self.lattice_range(level, i).0
            };
            (cam, start)
        };
        let preferred = [centred(0).1, centred(1).1];
        let columns = seen.and_then(|(s, reach)| {
            let held = |c| self.held_cells(s, reach, c);
            let own = preferred.map(|c| floor_to(c + SCROLL_STEP / 2, SCROLL_STEP));
            let best = self.best_columns(s, reach, preferred)?;
            let best = if held(best) as f64 * MOVE_SHARE > held(own) as f64 {
                best
            } else {
                own
            };
            Some(match previous {
                Some(p)
                    if held([p.start[0], p.start[1]]) as f64 >= KEEP_SHARE * held(best) as f64 =>
                {
                    [p.start[0], p.start[1]]
                }
                _ => best,
            })
        });
        for i in 0..3 {
            let n = self.dims[i] as i64;
            let step = if i == 2 { 1 } else { SCROLL_STEP };
            let (lo, hi) = self.lattice_range(level, i);
            start[i] = if hi - lo <= n {
                // The whole scene fits along this axis: centre the window on it, fixed.
                lo - floor_to((n - (hi - lo)) / 2, step)
            } else {
                let (cam, centred) = centred(i);
                let best = seen.filter(|_| i == 2).and_then(|(s, reach)| {
                    Some((
                        &s.bins[..],
                        reach,
                        self.best_start(level, &s.bins, reach, cam)?,
                    ))
                });
                let wanted = if let (true, Some(c)) = (i < 2, columns) {
                    floor_to(c[i], SCROLL_STEP)
                } else if let Some((s, reach, best)) = best {
                    // Along w, over what was seen: keep the window while it is worth nearly as
                    // much as the best one would be.
                    let lowest = lowest_bin(s);
                    let worth = |start| self.worth(level, s, lowest, reach, start);
                    match previous {
                        Some(p) if worth(p.start[2]) >= KEEP_SHARE * worth(best) => p.start[2],
                        _ => best,
                    }
                } else if i == 2 {
                    // Along w: keep the window while the camera is in its middle half.
                    match previous {
                        Some(p)
                            if (cam - (p.start[2] as f64 + n as f64 / 2.0)).abs()
                                <= n as f64 / 4.0 =>
                        {
                            p.start[2]
                        }
                        _ => centred,
                    }
                } else {
                    floor_to(centred + step / 2, step)
                };
                wanted.clamp(lo, hi - n)
            };
        }
        Placement { start }
    }

    /// `level`'s window at `placement` as a grid: world origin of its first voxel, voxel and
    /// dims (window coordinates, before the toroidal wrap).
    pub fn window(&self, level: u32, placement: Placement) -> SliceGrid {
        let voxel = self.voxel(level);
        let mut grid = self.level_shape(level);
        for (i, a) in self.axes().into_iter().enumerate() {
            grid.origin[a] = self.anchor(level)[a] + placement.start[i] as f64 * voxel;
        }
        grid
    }

    /// The lattice columns of `level`'s whole window at `placement`.
    pub fn columns(&self, placement: Placement) -> ColumnRect {
        let s = placement.start;
        ColumnRect {
            min: [s[0], s[1]],
            max: [s[0] + self.dims[0] as i64, s[1] + self.dims[1] as i64],
        }
    }

    /// The columns of `level`'s window at `placement` that a world box's voxelization can
    /// write: its footprint along u and v, a voxel wider on each side (possibly empty).
    pub fn box_columns(&self, level: u32, placement: Placement, b: &Aabb) -> ColumnRect {
        let voxel = self.voxel(level);
        let window = self.columns(placement);
        let mut rect = window;
        for (i, a) in self.axes().into_iter().take(2).enumerate() {
            let lo = ((b.min[a] - self.anchor(level)[a]) / voxel).floor() as i64 - 1;
            let hi = ((b.max[a] - self.anchor(level)[a]) / voxel).ceil() as i64 + 1;
            rect.min[i] = lo.clamp(window.min[i], window.max[i]);
            rect.max[i] = hi.clamp(window.min[i], window.max[i]);
        }
        rect
    }

    /// Disjoint rectangles covering the non-empty `rects` (rectangles that meet are merged into
    /// the one around both), or the whole window at `placement` when they would cover more
    /// than half of it (one pass over all is then cheaper than many).
    pub fn cover(&self, placement: Placement, rects: Vec<ColumnRect>) -> Vec<ColumnRect> {
        let window = self.columns(placement);
        let meet = |a: &ColumnRect, b: &ColumnRect| {
            (0..2).all(|i| a.min[i] < b.max[i] && b.min[i] < a.max[i])
        };
        let mut out: Vec<ColumnRect> = Vec::new();
        for mut r in rects.into_iter().filter(|r| !r.is_empty()) {
            // Absorb every rectangle r meets, growing r, until it meets none.
            while let Some(k) = out.iter().position(|o| meet(o, &r)) {
                let o = out.swap_remove(k);
                for i in 0..2 {
                    r.min[i] = r.min[i].min(o.min[i]);
                    r.max[i] = r.max[i].max(o.max[i]);
                }
            }
            out.push(r);
        }
        let area = |r: &ColumnRect| (r.max[0] - r.min[0]) * (r.max[1] - r.min[1]);
        if 2 * out.iter().map(area).sum::<i64>() > area(&window) {
            return vec![window];
        }
        out
    }

    /// The columns `now` covers that `before` did not (up to two rectangles), or the whole
    /// window when the windows differ along w or share no column.
    pub fn band(&self, before: Placement, now: Placement) -> Vec<ColumnRect> {
        let (a, b) = (self.columns(before), self.columns(now));
        let disjoint = (0..2).any(|i| a.max[i] <= b.min[i] || b.max[i] <= a.min[i]);
        if before.start[2] != now.start[2] || disjoint {
            return vec![b];
        }
        if before == now {
            return Vec::new();
        }
        // The part of b outside a along u (whole height of b), then along v (within a's u).
        let mut rects = Vec::new();
        let (u0, u1) = (b.min[0].max(a.min[0]), b.max[0].min(a.max[0]));
        for r in [
            ColumnRect {
                min: b.min,
                max: [u0, b.max[1]],
            },
            ColumnRect {
                min: [u1, b.min[1]],
                max: b.max,
            },
            ColumnRect {
                min: [u0, b.min[1]],
                max: [u1, b.min[1].max(a.min[1])],
            },
            ColumnRect {
                min: [u0, b.max[1].min(a.max[1])],
                max: [u1, b.max[1]],
            },
        ] {
            if !r.is_empty() {
                rects.push(r);
            }
        }
        rects
    }

    /// The storage rectangles of `rect` (columns of `level`'s window at `placement`), each with
    /// the transform of its tile (a level's storage is toroidal, see docs/cascades.md).
    pub fn pieces(&self, level: u32, placement: Placement, rect: ColumnRect) -> Vec<Piece> {
        let voxel = self.voxel(level);
        let axes = self.axes();
        let n = [self.dims[0] as i64, self.dims[1] as i64];
        // Split each axis where the lattice index crosses a multiple of n.
        let split = |i: usize| -> Vec<(i64, i64)> {
            let mut parts = Vec::new();
            let mut g = rect.min[i];
            while g < rect.max[i] {
                let end = ((g.div_euclid(n[i]) + 1) * n[i]).min(rect.max[i]);
                parts.push((g, end));
                g = end;
            }
            parts
        };
        let mut pieces = Vec::new();
        for &(u0, u1) in &split(0) {
            for &(v0, v1) in &split(1) {
                let mut origin = self.anchor(level);
                origin[axes[0]] += (u0.div_euclid(n[0]) * n[0]) as f64 * voxel;
                origin[axes[1]] += (v0.div_euclid(n[1]) * n[1]) as f64 * voxel;
                origin[axes[2]] += placement.start[2] as f64 * voxel;
                let tile = SliceGrid {
                    origin,
                    ..self.level_shape(level)
                };
                pieces.push(Piece {
                    columns: ColumnRect {
                        min: [u0, v0],
                        max: [u1, v1],
                    },
                    offset: [u0.rem_euclid(n[0]) as u32, v0.rem_euclid(n[1]) as u32],
                    extent: [(u1 - u0) as u32, (v1 - v0) as u32],
                    voxel_from_world: tile.voxel_from_world(),
                });
            }
        }
        pieces
    }

    /// The world box of `level`'s window at `placement`.
    pub fn window_box(&self, level: u32, placement: Placement) -> Aabb {
        let g = self.window(level, placement);
        let size = DVec3::new(g.dims[0] as f64, g.dims[1] as f64, g.dims[2] as f64) * g.voxel;
        Aabb {
            min: g.origin,
            max: g.origin + size,
        }
    }

    /// Where storage brick 0 of `level`'s window at `placement` starts: the window's first
    /// column modulo the raster, along u and v.
    pub fn storage_offset(&self, placement: Placement) -> [u32; 2] {
        [
            placement.start[0].rem_euclid(self.dims[0] as i64) as u32,
            placement.start[1].rem_euclid(self.dims[1] as i64) as u32,
        ]
    }

    /// Every side open (see [`Self::open_sides`]): a single grid, which holds the whole scene.
    pub const ALL_SIDES_OPEN: u32 = 0o77;

    /// The sides of `level`'s window at `placement` that lie past the scene's box padded by R
    /// (bit i: the low side along axis i, u v w; bit 3 + i: the high side): nothing lies
    /// beyond them, so the AO pass blends in no coarser level there.
    pub fn open_sides(&self, level: u32, placement: Placement) -> u32 {
        let b = self.window_box(level, placement);
        let mut mask = 0;
        for (i, a) in self.axes().into_iter().enumerate() {
            if b.min[a] <= self.scene.min[a] {
                mask |= 1 << i;
            }
            if b.max[a] >= self.scene.max[a] {
                mask |= 8 << i;
            }
        }
        mask
    }

    /// Width of the band, in voxels of each level, over which a level hands over to the next:
    /// an eighth of the most slices a level has (12 voxels), or of the raster where that is
    /// less. Along w a level of fewer slices holds the scene's whole extent, with no border.
    pub fn blend_band_voxels(&self) -> f32 {
        (self.dims[0].min(self.dims[1]).min(MAX_CASCADE_SLICES) / 8).max(2) as f32
    }
}

/// Bytes of slicemap memory one level of `grid`'s shape takes with `slots` frame slots: a slab
/// image per slot, the static slabs and the overlap scratch; a repacked slicemap per slot.
pub fn level_bytes(grid: &SliceGrid, slots: usize, layout: SlicemapLayout) -> u64 {
    grid.slab_bytes() * (slots as u64 + 2) + layout.bytes(grid) * slots as u64
}

/// A grid of `uvw` (raster u, v and slices) voxels of `voxel`, at the origin.
fn level_grid(voxel: f64, uvw: [u32; 3], depth_axis: usize) -> SliceGrid {
    let mut grid = SliceGrid {
        origin: DVec3::ZERO,
        voxel,
        dims: [0; 3],
        depth_axis,
    };
    for (i, a) in grid.axes().into_iter().enumerate() {
        grid.dims[a] = uvw[i];
    }
    grid.dims[depth_axis] = grid.dims[depth_axis].min(MAX_SLICES);
    grid
}

/// The smallest raster a cascade level may have: room for the sphere's reach from the shaded
/// point (2R + 1 voxels) and the blend band on each side, in steps.
fn smallest_raster(voxels_per_radius: f64) -> u32 {
    let reach = (2.0 * voxels_per_radius + 1.0).ceil() as u32;
    round_up(4 * reach + 16, SCROLL_STEP as u32)
}

/// The bin of `seen` (pixels per bin along w) past the lowest [`LOWEST_QUANTILE`] of its
/// pixels: the lowest of what was seen, stray pixels below the ground left out.
fn lowest_bin(seen: &[u32]) -> Option<usize> {
    let total: u64 = seen.iter().map(|c| *c as u64).sum();
    let mut below = 0u64;
    seen.iter().position(|c| {
        below += *c as u64;
        below as f64 > LOWEST_QUANTILE * total as f64
    })
}

/// `x` rounded up to a multiple of `step`, saturating at the largest multiple below 2^32.
fn round_up(x: u32, step: u32) -> u32 {
    x.div_ceil(step)
        .checked_mul(step)
        .unwrap_or(u32::MAX / step * step)
}

fn floor_to(x: i64, step: i64) -> i64 {
    x.div_euclid(step) * step
}

fn ceil_to(x: i64, step: i64) -> i64 {
    -floor_to(-x, step)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn city() -> Aabb {
        Aabb {
            min: DVec3::new(-1000.0, -2.0, -1000.0),
            max: DVec3::new(1000.0, 60.0, 1000.0),
        }
    }

    fn plan(bounds: &Aabb, desc: CascadeDesc) -> Result<Cascade> {
        Cascade::plan(
            bounds,
            0.5,
            4.0,
            &LatticePlanes::NONE,
            &desc,
            1,
            SlicemapLayout::default(),
            GridLimits::default(),
        )
    }

    #[test]
    fn a_small_scene_keeps_its_single_grid() {
        let room = Aabb {
            min: DVec3::new(-10.0, 0.0, -10.0),
            max: DVec3::new(10.0, 3.0, 10.0),
        };
        let c = plan(&room, CascadeDesc::default()).unwrap();
        assert!(!c.scrolls());
        let grid = SliceGrid::fit(&room, 0.5, 4.0, GridLimits::default()).unwrap();
        assert_eq!(c.window(0, c.place(0, DVec3::ZERO, None, None)), grid);
        let pieces = c.pieces(
            0,
            c.place(0, DVec3::ZERO, None, None),
            c.columns(c.place(0, DVec3::ZERO, None, None)),
        );
        assert_eq!(pieces.len(), 1);
        assert_eq!(pieces[0].voxel_from_world, grid.voxel_from_world());
    }

    #[test]
    fn a_city_gets_levels_within_the_budget() {
        let desc = CascadeDesc::default();
        let c = plan(&city(), desc).unwrap();
        assert!(c.scrolls());
        assert!(c.levels() >= 2, "{c:?}");
        let bytes =
            level_bytes(&c.level_shape(0), 1, SlicemapLayout::default()) * c.levels() as u64;
        assert!(bytes <= desc.budget_bytes, "{bytes}");
        assert_eq!(c.dims()[0] % SCROLL_STEP as u32, 0);
    }

    #[test]
    fn level_0_puts_a_face_on_the_lattice_planes_and_the_coarser_levels_stay() {
        let desc = CascadeDesc::default();
        let centred = plan(&city(), desc).unwrap();
        let planes = LatticePlanes([Some(3.3), Some(0.15), None]);
        let c = Cascade::plan(
            &city(),
            0.5,
            4.0,
            &planes,
            &desc,
            1,
            SlicemapLayout::default(),
            GridLimits::default(),
        )
        .unwrap();
        let g0 = c.level_shape(0);
        for a in 0..2 {
            let k = (planes.0[a].unwrap() - g0.origin[a]) / g0.voxel;
            assert!((k - k.round()).abs() < 1e-9, "axis {a}: {k}");
        }
        assert_eq!(g0.origin.z, centred.level_shape(0).origin.z);
        for l in 1..c.levels() {
            assert_eq!(c.level_shape(l), centred.level_shape(l));
        }
        // Level l's lattice index of a world point, from level 0's coordinates and the offset.
        let x = DVec3::new(123.456, 7.89, -654.321);
        let p0 = g0.voxel_from_world().transform_point3(x);
        for l in 1..c.levels() {
            let from_offset = ((p0 + c.coarse_offset()) / (1u64 << l) as f64).floor();
            let direct = c
                .level_shape(l)
                .voxel_from_world()
                .transform_point3(x)
                .floor();
            assert_eq!(from_offset, direct, "level {l}");
        }
    }

    #[test]
    fn too_small_a_budget_names_one_that_works() {
        let desc = CascadeDesc {
            budget_bytes: 1 << 16,
            levels: None,
            ..Default::default()
        };
        let err = plan(&city(), desc).unwrap_err().to_string();
        assert!(err.contains("smallest budget that works is"), "{err}");
        let mib: u64 = err
            .split("works is ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap();
        let ok = CascadeDesc {
            budget_bytes: mib << 20,
            levels: Some(1),
            ..Default::default()
        };
        assert!(plan(&city(), ok).is_ok());
    }

    #[test]
    fn windows_follow_the_camera_in_steps_and_bands_cover_the_new_columns() {
        let c = plan(&city(), CascadeDesc::default()).unwrap();
        let a = c.place(0, DVec3::new(10.0, 1.7, 3.0), None, None);
        let b = c.place(0, DVec3::new(13.3, 1.7, 1.1), Some(a), None);
        for p in [a, b] {
            assert_eq!(p.start[0] % SCROLL_STEP, 0);
            assert_eq!(p.start[1] % SCROLL_STEP, 0);
        }
        assert_ne!(a, b);
        let bands = c.band(a, b);
        let (ra, rb) = (c.columns(a), c.columns(b));
        let inside = |r: &ColumnRect, u: i64, v: i64| {
            u >= r.min[0] && u < r.max[0] && v >= r.min[1] && v < r.max[1]
        };
        // Every column of b is in a or in exactly one band rectangle, and no band column is in a.
        for u in (rb.min[0]..rb.max[0]).step_by(3) {
            for v in (rb.min[1]..rb.max[1]).step_by(3) {
                let n = bands.iter().filter(|r| inside(r, u, v)).count();
                assert_eq!(n, if inside(&ra, u, v) { 0 } else { 1 }, "({u}, {v})");
            }
        }
    }

    #[test]
    fn pieces_tile_storage_without_overlap() {
        let c = plan(&city(), CascadeDesc::default()).unwrap();
        let p = c.place(1, DVec3::new(123.0, 1.7, -77.0), None, None);
        let pieces = c.pieces(1, p, c.columns(p));
        let n = c.dims();
        let area: u64 = pieces
            .iter()
            .map(|q| q.extent[0] as u64 * q.extent[1] as u64)
            .sum();
        assert_eq!(area, n[0] as u64 * n[1] as u64);
        for q in &pieces {
            assert!(q.offset[0] + q.extent[0] <= n[0] && q.offset[1] + q.extent[1] <= n[1]);
        }
        // A world point in the window lands in its own storage column.
        let window = c.window(1, p);
        let x = window.origin + DVec3::new(3.5, 4.25, 5.5) * window.voxel;
        let g = window.voxel_from_world().transform_point3(x);
        let off = c.storage_offset(p);
        let want = [(g.x as u32 + off[0]) % n[0], (g.y as u32 + off[1]) % n[1]];
        let hits: Vec<_> = pieces
            .iter()
            .filter_map(|q| {
                let s = q.voxel_from_world.transform_point3(x);
                let inside = (0..2).all(|i| {
                    s[i] >= q.offset[i] as f64 && s[i] < (q.offset[i] + q.extent[i]) as f64
                });
                inside.then_some([s.x as u32, s.y as u32])
            })
            .collect();
        assert_eq!(hits, vec![want]);
    }

    /// What a level saw: `bins` (index, pixels) along w and `cells` (u, v, pixels) across it,
    /// its cells centred on `camera`.
    fn seen_at(
        c: &Cascade,
        level: u32,
        camera: DVec3,
        bins: &[(usize, u32)],
        cells: &[(usize, usize, u32)],
    ) -> LevelSeen {
        let mut b = vec![0; MAX_BINS as usize];
        for &(i, n) in bins {
            b[i] = n;
        }
        let side = CELLS as usize;
        let mut grid = vec![0; side * side];
        for &(u, v, n) in cells {
            grid[v * side + u] = n;
        }
        LevelSeen {
            bins: b,
            cells: grid,
            at: c.cells(level, camera),
        }
    }

    #[test]
    fn levels_sit_over_what_the_view_saw() {
        let c = plan(&city(), CascadeDesc::default()).unwrap();
        let camera = DVec3::new(0.0, 40.0, 48.0);
        let reach = 50;
        let n = c.dims()[2] as i64;
        let eye = c.place(0, camera, None, None);
        // Seen: the ground only, the lowest four bins of level 0 (8 voxels each).
        let bins = c.bins(0);
        let ground: Vec<(usize, u32)> = (0..4).map(|i| (i, 100)).collect();
        let seen = seen_at(&c, 0, camera, &ground, &[]);
        let p = c.place(0, camera, None, Some((&seen, reach)));
        let (lo, hi) = (bins.base, bins.base + 4 * 8);
        // The bins start at the scene's lowest index, where the window stops: reach to spare
        // above them.
        assert!(p.start[2] <= lo && hi + reach <= p.start[2] + n, "{p:?}");
        assert!(
            !(eye.start[2] <= lo && hi <= eye.start[2] + n),
            "the eye's slices hold it too"
        );
        // A few pixels elsewhere: the level stays where it holds nearly all.
        let more: Vec<_> = ground.iter().copied().chain([(60, 5)]).collect();
        let seen_more = seen_at(&c, 0, camera, &more, &[]);
        let kept = c.place(0, camera, Some(p), Some((&seen_more, reach)));
        assert_eq!(kept.start[2], p.start[2]);
        // Across w, nothing seen in the cells: the eye's own columns.
        assert_eq!(p.start[..2], eye.start[..2]);
        // Seen only two windows ahead along u: the columns follow it, holding it within
        // their margins.
        let ahead: Vec<(usize, usize, u32)> = (40..44)
            .flat_map(|u| (20..28).map(move |v| (u, v, 10)))
            .collect();
        let seen_ahead = seen_at(&c, 0, camera, &ground, &ahead);
        let moved = c.place(0, camera, None, Some((&seen_ahead, reach)));
        let at = seen_ahead.at;
        let (first, last) = (
            at.origin[0] + 40 * at.size[0],
            at.origin[0] + 44 * at.size[0],
        );
        let nu = c.dims()[0] as i64;
        assert!(
            moved.start[0] + reach <= first && last <= moved.start[0] + nu - reach,
            "{moved:?} against columns {first} to {last}"
        );
        assert!(moved.start[0] > eye.start[0]);
        // Seen near the eye's columns as much as there: they stay.
        let near: Vec<(usize, usize, u32)> = (22..26)
            .flat_map(|u| (20..28).map(move |v| (u, v, 10)))
            .collect();
        let both: Vec<_> = near.iter().chain(&ahead).copied().collect();
        let seen_both = seen_at(&c, 0, camera, &ground, &both);
        let stayed = c.place(0, camera, None, Some((&seen_both, reach)));
        assert_eq!(stayed.start[..2], eye.start[..2]);
    }

    #[test]
    fn a_window_side_past_the_scene_is_open() {
        let c = plan(&city(), CascadeDesc::default()).unwrap();
        let (first, last) = c.lattice_range(0, 2);
        let n = c.dims()[2] as i64;
        let at = |w: i64| Placement {
            start: [8000, 8000, w],
        };
        // The floor at the scene's: the low side along w is open, nothing else (a 2 km city
        // is wider than the window, and taller than its slices).
        assert_eq!(c.open_sides(0, at(first)), 4);
        assert_eq!(c.open_sides(0, at(first + 1)), 0);
        assert_eq!(c.open_sides(0, at(last - n)), 32);
        // The coarsest level holds the city's whole height: both sides along w.
        let top = c.levels() - 1;
        let (first, _) = c.lattice_range(top, 2);
        assert_eq!(c.open_sides(top, at(first)) & 36, 36);
    }

    #[test]
    fn along_w_a_level_holds_the_ground_unless_far_more_is_seen_higher_up() {
        let c = plan(&city(), CascadeDesc::default()).unwrap();
        let camera = DVec3::new(0.0, 40.0, 48.0);
        let reach = 22;
        let n = c.dims()[2] as i64;
        let bins = c.bins(0);
        let (first_index, last_index) = c.lattice_range(0, 2);
        // Held with `reach` to spare, but for a side past the scene's bounds.
        let holds = |p: Placement, first: usize, last: usize| {
            let (lo, hi) = (
                bins.base + 8 * first as i64,
                bins.base + 8 * (last as i64 + 1),
            );
            let (start, end) = (p.start[2], p.start[2] + n);
            let low = if start <= first_index {
                start
            } else {
                start + reach
            };
            let high = if end >= last_index { end } else { end - reach };
            low <= lo && hi <= high
        };
        // The ground (bins 7 and 8, near the scene's floor) and walls and roofs higher up (bins
        // 20 to 25, beyond a window's reach from the ground), a stray pixel below the ground:
        // the walls hold 4 times the ground's pixels, and the level holds the ground.
        let mut seen: Vec<(usize, u32)> = vec![(0, 1), (7, 400), (8, 400)];
        seen.extend((20..26).map(|i| (i, 534)));
        let p = c.place(
            0,
            camera,
            None,
            Some((&seen_at(&c, 0, camera, &seen, &[]), reach)),
        );
        assert!(holds(p, 7, 8), "{p:?}");
        assert!(!holds(p, 20, 25), "{p:?}");
        // The ground's bins are held with the window's floor at the scene's: no room below.
        assert!(p.start[2] <= first_index, "{p:?}");
        // Ten times the ground's pixels higher up: the level holds those.
        seen.truncate(3);
        seen.extend((20..26).map(|i| (i, 1334)));
        let q = c.place(
            0,
            camera,
            None,
            Some((&seen_at(&c, 0, camera, &seen, &[]), reach)),
        );
        assert!(holds(q, 20, 25) && !holds(q, 7, 8), "{q:?}");
        // Having held the ground, it keeps it while that is worth nearly as much as the best
        // (walls of 8.6 times its pixels: 8 x 800 = 6,400 against 6,900).
        seen.truncate(3);
        seen.extend((20..26).map(|i| (i, 1150)));
        let now = seen_at(&c, 0, camera, &seen, &[]);
        let fresh = c.place(0, camera, None, Some((&now, reach)));
        assert!(holds(fresh, 20, 25), "{fresh:?}");
        let kept = c.place(0, camera, Some(p), Some((&now, reach)));
        assert_eq!(kept.start[2], p.start[2]);
    }
}
