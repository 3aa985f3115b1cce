//! The module's objects: added, moved and removed by the host, turned into voxelizer draws.

use super::{AoModule, Motion, ObjectDesc, ObjectId};
use crate::bounds::{overlap_layers, Aabb};
use crate::desc::{position_bytes, POSITION_FORMATS};
use crate::error::{Error, Result};
use crate::passes::slab::VoxelDraw;
use crate::passes::voxelize_surface::check_surface_mesh;
use ash::vk;
use glam::DMat4;

pub(super) struct Object {
    pub(super) desc: ObjectDesc,
    pub(super) world_bounds: Aabb,
    /// A static object's place among the static draws.
    static_place: Option<u32>,
}

impl Object {
    pub(super) fn new(desc: ObjectDesc) -> Self {
        Self {
            world_bounds: desc.bounds.transformed(&desc.world_from_object),
            desc,
            static_place: None,
        }
    }
}

impl AoModule {
    /// Adds an object; it is voxelized from the next [`Self::record_voxelize`] on (a static one
    /// makes the static cache voxelize the columns its box covers again).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when the mesh's count is not a multiple of 3, its position format
    /// is not one of [`POSITION_FORMATS`], its vertex stride is smaller than a position (0
    /// included) or over the device's `maxVertexInputBindingStride`, its index type is not UINT16 or UINT32 or its index offset not aligned to
    /// it, or the transform, bounds or thin-solid thickness are not finite. The buffers
    /// themselves cannot be seen from here (see Safety).
    ///
    /// # Safety
    /// `desc.mesh`'s buffers are buffers of the context's device, with VERTEX_BUFFER usage (and
    /// INDEX_BUFFER for the indices; STORAGE_BUFFER too for a surface mesh), large enough for
    /// every vertex and index the mesh reads, and stay alive and unchanged in layout until the
    /// object is removed and every frame recorded with it has completed.
    pub unsafe fn add_object(&mut self, desc: ObjectDesc) -> Result<ObjectId> {
        if desc.mesh.count % 3 != 0 {
            return Err(Error::InvalidArgument(format!(
                "object '{}': {} vertices or indices is not a triangle list",
                desc.name, desc.mesh.count
            )));
        }
        if !POSITION_FORMATS.contains(&desc.mesh.position_format) {
            return Err(Error::InvalidArgument(format!(
                "object '{}': vertex position format {:?} is not one of {POSITION_FORMATS:?}",
                desc.name, desc.mesh.position_format
            )));
        }
        let m = &desc.mesh;
        let position_bytes = position_bytes(m.position_format);
        if m.vertex_stride < position_bytes {
            return Err(Error::InvalidArgument(format!(
                "object '{}': vertex stride {} is smaller than a {:?} position ({position_bytes} bytes)",
                desc.name, m.vertex_stride, m.position_format
            )));
        }
        let max_stride = self.ctx.limits().max_vertex_input_binding_stride;
        if m.vertex_stride > max_stride {
            return Err(Error::InvalidArgument(format!(
                "object '{}': vertex stride {} is over the device's maxVertexInputBindingStride {max_stride}",
                desc.name, m.vertex_stride
            )));
        }
        if let Some(ix) = m.indices {
            let size = match ix.index_type {
                vk::IndexType::UINT16 => 2,
                vk::IndexType::UINT32 => 4,
                other => {
                    return Err(Error::InvalidArgument(format!(
                        "object '{}': index type {other:?} is not UINT16 or UINT32",
                        desc.name
                    )))
                }
            };
            if ix.offset % size != 0 {
                return Err(Error::InvalidArgument(format!(
                    "object '{}': index offset {} is not a multiple of the index size {size}",
                    desc.name, ix.offset
                )));
            }
        }
        if desc.surface || desc.mean_thickness.is_some() {
            check_surface_mesh(&desc.name, &desc.mesh)?;
        }
        if !desc.world_from_object.is_finite()
            || !desc.bounds.is_valid()
            || desc
                .thin_solid_thickness
                .is_some_and(|t| !t.is_finite() || !desc.surface)
            || desc.mean_thickness.is_some_and(|t| !t.is_finite())
        {
            return Err(Error::InvalidArgument(format!(
                "object '{}': transform, bounds and thin-solid thickness must be finite (the thickness only with surface)",
                desc.name
            )));
        }
        let id = ObjectId(self.next_id);
        self.next_id += 1;
        let mut object = Object::new(desc);
        if object.desc.motion == Motion::Static {
            self.static_changed(&[object.world_bounds]);
            object.static_place = Some(self.statics.insert(&object));
        }
        self.objects.push(id, object);
        Ok(id)
    }

    /// Moves object `id` (object to world, f64) from the next [`Self::record_voxelize`] on;
    /// moving a static object makes the static cache voxelize the columns its old and new boxes
    /// cover again.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for a non-finite transform or an unknown id.
    pub fn set_transform(&mut self, id: ObjectId, world_from_object: DMat4) -> Result<()> {
        if !world_from_object.is_finite() {
            return Err(Error::InvalidArgument(
                "object transform must be finite".into(),
            ));
        }
        let o = self.objects.get_mut(id)?;
        let before = o.world_bounds;
        o.desc.world_from_object = world_from_object;
        o.world_bounds = o.desc.bounds.transformed(&world_from_object);
        if o.desc.motion == Motion::Static {
            let after = o.world_bounds;
            if let Some(place) = o.static_place {
                self.statics.remove(place);
            }
            o.static_place = Some(self.statics.insert(o));
            self.static_changed(&[before, after]);
        }
        Ok(())
    }

    /// Removes object `id`; later recordings no longer read its buffers (command buffers already
    /// recorded still do until they complete). Removing a static object makes the static cache
    /// voxelize the columns its box covered again.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an unknown id.
    pub fn remove_object(&mut self, id: ObjectId) -> Result<()> {
        let o = self.objects.remove(id)?;
        if let Some(place) = o.static_place {
            self.statics.remove(place);
            self.static_changed(&[o.world_bounds]);
        }
        if self.objects.is_empty() {
            // Nothing left to overlap: the overlap scratch goes, once its frames completed,
            // and the module's memory is what it was when created.
            let scratch: Vec<_> = self
                .gpu
                .levels
                .iter_mut()
                .filter_map(|l| l.voxelize.take_scratch())
                .collect();
            if !scratch.is_empty() {
                self.retire_after_frames(Box::new(scratch));
            }
        }
        Ok(())
    }

    /// A static object changed within `boxes` (world): a new static generation, whose static
    /// slabs need only those boxes' columns voxelized again (see [`super::statics::StaticLog`]).
    fn static_changed(&mut self, boxes: &[Aabb]) {
        self.static_generation += 1;
        self.static_log.record(self.static_generation, boxes);
    }

    /// The dynamic objects as draws in world space (their transforms still to be composed
    /// with a level's), with their overlap layers and world boxes.
    pub(super) fn dynamic_draws(&self) -> Vec<PlacedDraw> {
        let objects: Vec<&Object> = self
            .objects
            .iter()
            .filter(|o| o.desc.motion == Motion::Dynamic)
            .collect();
        // Surfaces are OR-ed in layer 0 and take no part in the colouring.
        let solid_boxes: Vec<Aabb> = objects
            .iter()
            .filter(|o| !o.desc.surface)
            .map(|o| o.world_bounds)
            .collect();
        let mut solid_layers = overlap_layers(&solid_boxes).into_iter();
        objects
            .iter()
            .map(|o| {
                let layer = match o.desc.surface {
                    true => 0,
                    false => solid_layers.next().unwrap_or(0),
                };
                PlacedDraw::of(o, layer)
            })
            .collect()
    }
}

/// The module's objects by id. Ids only grow and objects are pushed in id order, so the list
/// stays sorted by id (the ids apart, so that finding one reads little memory); a removed
/// object leaves a gap, closed once gaps outnumber objects, so that removing from a long list
/// shifts nothing.
#[derive(Default)]
pub(super) struct Objects {
    ids: Vec<ObjectId>,
    list: Vec<Option<Object>>,
    live: usize,
}

impl Objects {
    /// Adds object `id`, newer than every id added before.
    pub(super) fn push(&mut self, id: ObjectId, o: Object) {
        self.ids.push(id);
        self.list.push(Some(o));
        self.live += 1;
    }

    pub(super) fn get_mut(&mut self, id: ObjectId) -> Result<&mut Object> {
        let i = self.position(id)?;
        self.list[i].as_mut().ok_or_else(|| unknown(id))
    }

    pub(super) fn remove(&mut self, id: ObjectId) -> Result<Object> {
        let i = self.position(id)?;
        let o = self.list[i].take().ok_or_else(|| unknown(id))?;
        self.live -= 1;
        if self.list.len() > 2 * self.live + 64 {
            let mut kept = self.list.iter().map(Option::is_some);
            self.ids.retain(|_| kept.next().unwrap_or(false));
            self.list.retain(Option::is_some);
        }
        Ok(o)
    }

    pub(super) fn is_empty(&self) -> bool {
        self.live == 0
    }

    /// The objects in id order.
    pub(super) fn iter(&self) -> impl Iterator<Item = &Object> {
        self.list.iter().flatten()
    }

    fn position(&self, id: ObjectId) -> Result<usize> {
        self.ids
            .binary_search_by_key(&id.0, |k| k.0)
            .map_err(|_| unknown(id))
    }
}

fn unknown(id: ObjectId) -> Error {
    Error::InvalidArgument(format!("no object {id:?}"))
}

/// A place in a list of draws: a draw, or in the static list a free place.
pub(super) trait DrawPlace {
    fn placed(&self) -> Option<&PlacedDraw>;
}

impl DrawPlace for PlacedDraw {
    fn placed(&self) -> Option<&PlacedDraw> {
        Some(self)
    }
}

impl DrawPlace for Option<PlacedDraw> {
    fn placed(&self) -> Option<&PlacedDraw> {
        self.as_ref()
    }
}

/// An object's draw with `voxel_from_object` still world from object, and its world box.
#[derive(Debug, Clone, Copy)]
pub(super) struct PlacedDraw {
    pub(super) world_bounds: Aabb,
    /// A solid's thickness: thinner than a level's voxel, it is drawn there as a thin
    /// solid ([`ObjectDesc::mean_thickness`](super::ObjectDesc::mean_thickness)).
    pub(super) mean_thickness: Option<f64>,
    pub(super) draw: VoxelDraw,
}

impl PlacedDraw {
    /// Object `o`'s draw in overlap layer `layer` (0 for a surface).
    pub(super) fn of(o: &Object, layer: u32) -> Self {
        PlacedDraw {
            world_bounds: o.world_bounds,
            mean_thickness: o.desc.mean_thickness.filter(|_| !o.desc.surface),
            draw: VoxelDraw {
                mesh: o.desc.mesh,
                voxel_from_object: o.desc.world_from_object,
                layer,
                surface: o.desc.surface,
                thin_solid_thickness: o.desc.thin_solid_thickness,
            },
        }
    }

    /// The draw into a region whose voxel coordinates are `voxel_from_world`, on a level of
    /// voxels `voxel` wide.
    pub(super) fn in_region(&self, voxel_from_world: &DMat4, voxel: f64) -> VoxelDraw {
        let draw = VoxelDraw {
            voxel_from_object: *voxel_from_world * self.draw.voxel_from_object,
            ..self.draw
        };
        match self.mean_thickness {
            // The rule of `voxelize_surface::voxelization` on this level's voxel.
            Some(t) if t.abs() < voxel => VoxelDraw {
                surface: true,
                thin_solid_thickness: Some(t),
                layer: 0,
                ..draw
            },
            _ => draw,
        }
    }
}
