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
/// their solids together gives their union. Greedy colouring of the overlap graph in order; no
/// overlaps at all is one layer.
pub fn overlap_layers(boxes: &[Aabb]) -> Vec<u32> {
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
