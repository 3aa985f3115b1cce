//! `SurfaceVoxelizer`: open (non-watertight) meshes voxelized as surfaces, OR-ed into the
//! slabs after the solids of overlap layer 0, inside the same rendering.
//!
//! An open mesh leaves unmatched crossings that XOR would turn into a flood of the rest of the
//! column. Instead each triangle sets the voxels it meets (see `glsl/voxelize_surface.frag` for
//! the rule, `reference::voxelize` for the CPU side). Why inside layer 0's rendering: colour
//! attachment logic ops happen in primitive order, so OR-ing after every XOR draw of the layer
//! cannot be undone by an XOR; later layers are OR-merged, and OR commutes. No extra barrier
//! or render pass.

use crate::error::Result;
use crate::geometry::{SceneGeometry, VERTEX_STRIDE};
use crate::grid::SliceGrid;
use crate::scene::Scene;
use crate::shaders;
use crate::vk::pipeline::{DescriptorSet, GraphicsDesc, Pipeline};
use crate::vk::Context;
use crate::voxelize::{push_object, SLAB_FORMAT, VOXELIZE_PUSH_SIZE};
use ash::vk;
use std::sync::Arc;

/// Whether an object is voxelized as a surface on `grid`: an open mesh, or a solid whose mean
/// thickness is under one voxel. Parity fill sets a voxel only when its centre is inside, so a
/// plate a quarter of a voxel thick would mostly vanish; its surface voxels keep it.
pub fn voxelized_as_surface(open: bool, mean_thickness: f64, grid: &SliceGrid) -> bool {
    open || mean_thickness < grid.voxel
}

/// Names of the objects of `scene` that are voxelized as surfaces on `grid`, for the user.
pub fn surface_names<'a>(scene: &'a Scene, grid: &SliceGrid) -> Vec<&'a str> {
    scene
        .objects
        .iter()
        .zip(scene.surfaces())
        .filter(|(o, open)| voxelized_as_surface(*open, o.mean_thickness(), grid))
        .map(|(o, _)| o.name.as_str())
        .collect()
}

/// Instances of each draw: the two halves of every triangle's column box.
const BOX_HALVES: u32 = 2;

pub struct SurfaceVoxelizer {
    ctx: Arc<Context>,
    pipeline: Pipeline,
    set: DescriptorSet,
}

impl SurfaceVoxelizer {
    /// A pipeline OR-ing into `grid.attachments()` slabs, reading triangles from `geometry`'s
    /// vertex buffer.
    pub fn new(ctx: &Arc<Context>, grid: &SliceGrid, geometry: &SceneGeometry) -> Result<Self> {
        let n = grid.attachments();
        let set = DescriptorSet::new(
            ctx,
            "voxelize surfaces",
            vk::ShaderStageFlags::VERTEX,
            &[vk::DescriptorType::STORAGE_BUFFER],
        )?;
        set.write_storage_buffer(0, geometry.vertices.buffer);
        let formats = vec![SLAB_FORMAT; n as usize];
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc {
                name: "voxelize surfaces",
                vertex: shaders::VOXELIZE_SURFACE_VERT,
                fragment: shaders::VOXELIZE_SURFACE_FRAG[(n - 1) as usize],
                vertex_stride: VERTEX_STRIDE,
                attributes: &[SceneGeometry::position_attribute()],
                color_formats: &formats,
                depth_format: None,
                logic_op: Some(vk::LogicOp::OR),
                set_layouts: &[set.layout],
                // The same block as the solid voxelizer's (see `push_object`).
                push_constant_size: VOXELIZE_PUSH_SIZE,
            },
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            pipeline,
            set,
        })
    }

    /// Records the draws of every surface object; must run inside the rendering of the slabs
    /// (viewport set), after the XOR draws.
    pub fn record(&self, cmd: vk::CommandBuffer, geometry: &SceneGeometry, grid: &SliceGrid) {
        let d = &self.ctx.device;
        self.pipeline.bind(cmd, &[self.set.set]);
        for o in geometry
            .objects
            .iter()
            .filter(|o| voxelized_as_surface(o.surface, o.thickness, grid))
        {
            push_object(&self.pipeline, cmd, grid, o);
            unsafe { d.cmd_draw(cmd, o.vertex_count, BOX_HALVES, o.first_vertex, 0) };
        }
    }
}
