//! `SceneGeometry`: the scene's triangles on the GPU, one vertex stream shared by the
//! voxelizer (positions) and the G-buffer (positions and normals).

use crate::error::Result;
use crate::scene::Scene;
use crate::vk::resources::Buffer;
use crate::vk::Context;
use ash::vk;
use glam::DVec3;
use std::sync::Arc;

/// Position (f32 x 3, relative to the object's local origin) then normal (f32 x 3).
pub const VERTEX_STRIDE: u32 = 24;

/// One object's range of the vertex stream.
#[derive(Debug, Clone)]
pub struct GpuObject {
    pub name: String,
    pub first_vertex: u32,
    pub vertex_count: u32,
    /// World position the object's vertices are relative to (its box centre), in f64: the f32
    /// vertex data stays precise however far the scene is from the world origin.
    pub local_origin: DVec3,
    /// Overlap layer (see `Scene::overlap_layers`).
    pub layer: u32,
    /// An open mesh, voxelized as a surface (OR) instead of a solid (XOR).
    pub surface: bool,
    /// `Object::mean_thickness`: solids thinner than a voxel are voxelized as surfaces too.
    pub thickness: f64,
}

pub struct SceneGeometry {
    pub vertices: Buffer,
    pub objects: Vec<GpuObject>,
    pub layers: u32,
}

impl SceneGeometry {
    /// Uploads the scene, unindexed: three vertices per triangle. Normals are the file's when
    /// it has usable ones, else the face normal.
    pub fn new(ctx: &Arc<Context>, scene: &Scene) -> Result<Self> {
        let layers = scene.overlap_layers();
        let surfaces = scene.surfaces();
        let mut data: Vec<f32> = Vec::new();
        let mut objects = Vec::new();
        for ((o, layer), surface) in scene.objects.iter().zip(&layers).zip(surfaces) {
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
                layer: *layer,
                surface,
                thickness: o.mean_thickness(),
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
        let layers = layers.iter().max().map_or(1, |m| m + 1);
        Ok(Self {
            vertices,
            objects,
            layers,
        })
    }

    pub fn bind(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        unsafe { device.cmd_bind_vertex_buffers(cmd, 0, &[self.vertices.buffer], &[0]) };
    }

    pub fn position_attribute() -> vk::VertexInputAttributeDescription {
        vk::VertexInputAttributeDescription {
            location: 0,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 0,
        }
    }

    pub fn normal_attribute() -> vk::VertexInputAttributeDescription {
        vk::VertexInputAttributeDescription {
            location: 1,
            binding: 0,
            format: vk::Format::R32G32B32_SFLOAT,
            offset: 12,
        }
    }
}
