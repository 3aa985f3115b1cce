//! The static objects: their draws, kept up to date object by object, and the log of where
//! they changed.

use super::objects::{Object, PlacedDraw};
use crate::bounds::{lowest_free_layer, Aabb, BoxIndex, BINNED_CELLS};

/// The static objects' draws in world space, each solid in an overlap layer of its own among
/// the static solids its box overlaps, and an index of their boxes. Adding, moving or removing
/// one object costs about its neighbours, not the whole list: a scene streaming objects in and
/// out does not rebuild 10,000 draws a frame.
///
/// A draw keeps its place in the list until its object goes; a freed place is taken by the
/// next one added. The places and layers depend on the history of changes, not only on the
/// objects; what they voxelize does not (XOR within a layer and OR across layers give the
/// union whatever the order and however disjoint boxes share a layer).
#[derive(Default)]
pub(super) struct StaticDraws {
    places: Vec<Option<PlacedDraw>>,
    /// Freed places, taken again first.
    free: Vec<u32>,
    /// The draws' world boxes, by place.
    index: BoxIndex,
    /// How many draws the index's cells were sized for; it is built again when the count has
    /// moved far from it, so that its cells keep suiting the boxes.
    indexed_for: usize,
}

impl StaticDraws {
    /// The draws by place, `None` where a place is free.
    pub(super) fn places(&self) -> &[Option<PlacedDraw>] {
        &self.places
    }

    /// How many draws there are.
    pub(super) fn len(&self) -> usize {
        self.places.len() - self.free.len()
    }

    /// The draws' boxes: item i is `places()[i]`.
    pub(super) fn index(&self) -> &BoxIndex {
        &self.index
    }

    /// Adds object `o`'s draw and returns its place; a solid takes the lowest layer that no
    /// static solid its box overlaps has.
    pub(super) fn insert(&mut self, o: &Object) -> u32 {
        let b = o.world_bounds;
        let layer = match o.desc.surface {
            // Surfaces are OR-ed in layer 0 and take no part in the colouring.
            true => 0,
            false => {
                let mut near = Vec::new();
                if !self.index.near(&b, BINNED_CELLS, &mut near) {
                    near.extend(0..self.places.len() as u32);
                }
                let places = &self.places;
                lowest_free_layer(
                    near.iter()
                        .filter_map(|&k| places[k as usize].as_ref())
                        .filter(|d| !d.draw.surface && d.world_bounds.overlaps(&b))
                        .map(|d| d.draw.layer),
                )
            }
        };
        let draw = Some(PlacedDraw::of(o, layer));
        let place = match self.free.pop() {
            Some(k) => {
                self.places[k as usize] = draw;
                k
            }
            None => {
                self.places.push(draw);
                self.places.len() as u32 - 1
            }
        };
        self.index.insert(place, &b);
        self.reindex_when_due();
        place
    }

    /// Removes the draw at `place` (one [`Self::insert`] returned).
    pub(super) fn remove(&mut self, place: u32) {
        let Some(d) = self.places.get_mut(place as usize).and_then(Option::take) else {
            return;
        };
        self.index.remove(place, &d.world_bounds);
        self.free.push(place);
        if self.len() == 0 {
            *self = Self::default();
        } else {
            self.reindex_when_due();
        }
    }

    /// Builds the index again, its cells sized for the boxes now, once the count has doubled
    /// or fallen to a quarter since it was last built (so the rebuilds cost O(1) a change).
    fn reindex_when_due(&mut self) {
        let n = self.len();
        if n <= 2 * self.indexed_for + 32 && 4 * n >= self.indexed_for {
            return;
        }
        let placed = || {
            self.places
                .iter()
                .enumerate()
                .filter_map(|(k, d)| d.as_ref().map(|d| (k as u32, d.world_bounds)))
        };
        let boxes: Vec<Aabb> = placed().map(|(_, b)| b).collect();
        let mut index = BoxIndex::suited_to(&boxes);
        for (k, b) in placed() {
            index.insert(k, &b);
        }
        self.index = index;
        self.indexed_for = n;
    }
}

/// The world boxes static changes touched, by the static generation they made: a level whose
/// static slabs were built at generation g and are still placed where they were needs only the
/// columns of the boxes logged after g voxelized again. Complete for the generations after
/// `complete_after`; cleared (and so a full rebuild) past [`StaticLog::MAX_BOXES`] boxes or
/// after a change it cannot place (`invalidate_static_cache`).
#[derive(Debug, Default)]
pub(super) struct StaticLog {
    boxes: Vec<(u64, Aabb)>,
    complete_after: u64,
}

impl StaticLog {
    /// Beyond this many boxes the log is dropped: a full rebuild is as cheap.
    const MAX_BOXES: usize = 4096;

    pub(super) fn record(&mut self, generation: u64, boxes: &[Aabb]) {
        if self.boxes.len() + boxes.len() > Self::MAX_BOXES {
            self.forget(generation);
        } else {
            self.boxes.extend(boxes.iter().map(|b| (generation, *b)));
        }
    }

    /// Generations up to `generation` cannot be placed: a level built before it rebuilds all.
    pub(super) fn forget(&mut self, generation: u64) {
        self.boxes.clear();
        self.complete_after = generation;
    }

    /// The boxes changed since generation `built`, or `None` when the log does not reach back
    /// that far.
    pub(super) fn since(&self, built: u64) -> Option<impl Iterator<Item = &Aabb>> {
        (built >= self.complete_after).then(|| {
            self.boxes
                .iter()
                .filter(move |(g, _)| *g > built)
                .map(|(_, b)| b)
        })
    }

    /// Drops the boxes no level needs: every level built at `oldest` or later.
    pub(super) fn prune(&mut self, oldest: u64) {
        self.boxes.retain(|(g, _)| *g > oldest);
        self.complete_after = self.complete_after.max(oldest);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::desc::{MeshRef, Motion, ObjectDesc};
    use ash::vk;
    use glam::{DMat4, DVec3};

    fn object(b: Aabb, surface: bool) -> Object {
        let mesh = MeshRef {
            vertex_buffer: vk::Buffer::null(),
            vertex_offset: 0,
            vertex_stride: 12,
            position_format: vk::Format::R32G32B32_SFLOAT,
            indices: None,
            first: 0,
            count: 36,
            base_vertex: 0,
        };
        let mut desc = ObjectDesc::solid("box", mesh, b, DMat4::IDENTITY, Motion::Static);
        desc.surface = surface;
        Object::new(desc)
    }

    /// Over a random history of adds and removes (a floor, clusters of overlapping boxes,
    /// surfaces), the draws are the objects present, and no two solids whose boxes overlap
    /// share a layer.
    #[test]
    fn layers_stay_a_colouring_of_the_overlaps_as_objects_come_and_go() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut statics = StaticDraws::default();
        let floor = Aabb {
            min: DVec3::new(-30.0, -1.0, -30.0),
            max: DVec3::new(30.0, 0.0, 30.0),
        };
        let mut live: Vec<(u32, Aabb)> = vec![(statics.insert(&object(floor, false)), floor)];
        let mut most_layers = 0;
        for step in 0..4000 {
            if next() < 0.55 || live.len() < 2 {
                // Clustered, so that boxes overlap in threes and fours.
                let c = DVec3::new(
                    (next() * 8.0).floor() * 6.0 - 24.0,
                    0.0,
                    next() * 40.0 - 20.0,
                ) + DVec3::splat(next() * 2.0);
                let b = Aabb {
                    min: c,
                    max: c + DVec3::new(1.0 + next() * 3.0, 1.0, 1.0 + next() * 3.0),
                };
                live.push((statics.insert(&object(b, next() < 0.1)), b));
            } else {
                let (place, _) = live.swap_remove(1 + (next() * (live.len() - 1) as f64) as usize);
                statics.remove(place);
            }
            assert_eq!(statics.len(), live.len(), "step {step}");
            let draws: Vec<&PlacedDraw> = live
                .iter()
                .map(|(p, b)| {
                    let d = statics.places()[*p as usize]
                        .as_ref()
                        .expect("a live place");
                    assert_eq!(
                        d.world_bounds, *b,
                        "step {step}: place {p} holds another box"
                    );
                    d
                })
                .collect();
            for (i, a) in draws.iter().enumerate() {
                for b in &draws[..i] {
                    let solids = !a.draw.surface && !b.draw.surface;
                    if solids && a.world_bounds.overlaps(&b.world_bounds) {
                        assert_ne!(a.draw.layer, b.draw.layer, "step {step}");
                    }
                }
                most_layers = most_layers.max(a.draw.layer + 1);
            }
        }
        assert!(
            most_layers >= 3,
            "the history never overlapped: {most_layers} layers"
        );
    }
}
