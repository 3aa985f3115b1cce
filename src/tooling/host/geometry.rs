//! `SceneGeometry`: the scene's triangles on the GPU, one vertex stream shared by the
//! voxelizer (positions) and the G-buffer (positions and normals).

use crate::bounds::Aabb;
use crate::error::Result;
use crate::grid::SliceGrid;
use crate::module::{Motion, ObjectDesc};
use crate::passes::voxelize_surface::voxelization;
use crate::passes::voxelize_surface::Voxelization;
use crate::tooling::scene::{Scene, ThinRule};
use crate::vk::resources::Buffer;
use crate::vk::Context;
use crate::MeshRef;
use ash::vk;
use glam::DVec3;
use std::sync::Arc;

/// Position (f32 x 3, relative to the object's local origin) then normal (f32 x 3).
pub const VERTEX_STRIDE: u32 = 24;

/// One object's range of the vertex stream.
#[derive(Debug, Clone)]
pub struct GpuObject {
    /// The scene object's name.
    pub name: String,
    /// First vertex of the object in the stream.
    pub first_vertex: u32,
    /// Vertices of the object: three per triangle.
    pub vertex_count: u32,
    /// World position the object's vertices are relative to (its box centre), in f64: the f32
    /// vertex data stays precise however far the scene is from the world origin.
    pub local_origin: DVec3,
    /// The object's box relative to `local_origin`.
    pub local_bounds: Aabb,
    /// An open mesh (see `Object::is_closed`).
    pub open: bool,
    /// `Object::signed_thickness`: solids thinner than a voxel are drawn as their
    /// thickened mid-surface.
    pub signed_thickness: f64,
}

/// The scene's vertex stream ([`VERTEX_STRIDE`] bytes per vertex, unindexed) and each object's
/// range of it.
pub struct SceneGeometry {
    /// Host-visible vertex buffer (VERTEX_BUFFER usage), written once at creation.
    pub vertices: Buffer,
    /// One range per scene object, in the scene's order.
    pub objects: Vec<GpuObject>,
    /// The scene's rule for thin solids.
    pub thin_rule: ThinRule,
}

impl SceneGeometry {
    /// Uploads the scene, unindexed: three vertices per triangle. Normals are the file's when
    /// it has usable ones, else the face normal.
    pub fn new(ctx: &Arc<Context>, scene: &Scene) -> Result<Self> {
        let mut data: Vec<f32> = Vec::new();
        let mut objects = Vec::new();
        for (o, open) in scene.objects.iter().zip(scene.surfaces()) {
            let local_origin = o.bounds().centre();
            let first_vertex = (data.len() / 6) as u32;
            for (t, tri) in o.triangles.iter().enumerate() {
                let p = o.triangle(t);
                // A zero-area triangle has no face normal; any unit vector keeps the G-buffer
                // finite (it covers no pixel centre unless rounding makes it a sliver).
                let face = (p[1] - p[0])
                    .cross(p[2] - p[0])
                    .try_normalize()
                    .unwrap_or(DVec3::Y);
                for (corner, &index) in tri.iter().enumerate() {
                    let n = o
                        .normals
                        .as_ref()
                        .map(|n| n[index as usize].normalize_or_zero())
                        .filter(|n| n.is_finite() && *n != DVec3::ZERO)
                        .unwrap_or(face);
                    let l = p[corner] - local_origin;
                    data.extend_from_slice(&[
                        l.x as f32, l.y as f32, l.z as f32, n.x as f32, n.y as f32, n.z as f32,
                    ]);
                }
            }
            let vertex_count = (data.len() / 6) as u32 - first_vertex;
            objects.push(GpuObject {
                name: o.name.clone(),
                first_vertex,
                vertex_count,
                local_origin,
                local_bounds: Aabb {
                    min: o.bounds().min - local_origin,
                    max: o.bounds().max - local_origin,
                },
                open,
                signed_thickness: o.signed_thickness(),
            });
        }
        let bytes: Vec<u8> = data.iter().flat_map(|f| f.to_ne_bytes()).collect();
        let vertices = Buffer::with_data(
            ctx,
            "scene vertices",
            &bytes,
            // Storage: the surface voxelizer pulls whole triangles (glsl/voxelize_surface.vert).
            vk::BufferUsageFlags::VERTEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER,
        )?;
        Ok(Self {
            vertices,
            objects,
            thin_rule: scene.thin_rule,
        })
    }

    /// The module's description of object `index`: its range of the vertex stream, read in
    /// place, placed where the scene has it, voxelized as `Scene::voxelization` says on `grid`
    /// (a surface when open, a thickened mid-surface when thinner than a voxel).
    pub fn object_desc(&self, index: usize, motion: Motion, grid: &SliceGrid) -> ObjectDesc {
        let o = &self.objects[index];
        let rule = self
            .thin_rule
            .apply(voxelization(o.open, o.signed_thickness, grid));
        ObjectDesc {
            name: o.name.clone(),
            mesh: MeshRef {
                vertex_buffer: self.vertices.handle(),
                vertex_offset: 0,
                vertex_stride: VERTEX_STRIDE,
                position_format: vk::Format::R32G32B32_SFLOAT,
                indices: None,
                first: o.first_vertex,
                count: o.vertex_count,
                base_vertex: 0,
            },
            world_from_object: glam::DMat4::from_translation(o.local_origin),
            bounds: o.local_bounds,
            motion,
            surface: rule != Voxelization::Solid,
            thin_solid_thickness: match rule {
                Voxelization::ThinSolid { thickness } => Some(thickness),
                _ => None,
            },
            // Coarser cascade levels follow the same rule as a grid of their voxel would
            // (the product's rule only: a measured alternative applies at every level).
            mean_thickness: (!o.open && self.thin_rule == ThinRule::default())
                .then_some(o.signed_thickness),
        }
    }

    /// Each object's transform that puts it where the scene has it (its local origin).
    pub fn rest_transforms(&self) -> Vec<glam::DMat4> {
        self.objects
            .iter()
            .map(|o| glam::DMat4::from_translation(o.local_origin))
            .collect()
    }

    /// Binds the vertex stream to binding 0.
    pub(crate) fn bind(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        unsafe { device.cmd_bind_vertex_buffers(cmd, 0, &[self.vertices.handle()], &[0]) };
    }

    /// The position attribute: location 0, R32G32B32_SFLOAT at offset 0.
    pub fn position_attribute() -> vk::VertexInputAttributeDescription {
        vk::VertexInputAttributeDescription {
            location: 0,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 0,
        }
    }

    /// The normal attribute: location 1, R32G32B32_SFLOAT at offset 12.
    pub fn normal_attribute() -> vk::VertexInputAttributeDescription {
        vk::VertexInputAttributeDescription {
            location: 1,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 12,
        }
    }
}
