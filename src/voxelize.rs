//! `VoxelizePass`: the solid slicemap, one geometry pass per overlap layer (Eisemann and
//! Décoret's XOR raster, with an OR merge that turns interpenetrating solids into their union).
//!
//! Output: `slabs`, a 2D-array RGBA32UI image of `grid.attachments()` layers, the size of the
//! grid's (u, v) raster. Slice s is bit s % 32 of channel (s % 128) / 32 of layer s / 128; it is
//! set when the centre of voxel (i, j, s) lies inside a solid.

use crate::error::Result;
use crate::geometry::{GpuObject, SceneGeometry, VERTEX_STRIDE};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::{set_viewport, DescriptorSet, GraphicsDesc, Pipeline};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use crate::voxelize_surface::{voxelized_as_surface, SurfaceVoxelizer};
use ash::vk;
use std::sync::Arc;

pub const SLAB_FORMAT: vk::Format = vk::Format::R32G32B32A32_UINT;

#[repr(C)]
#[derive(Clone, Copy)]
struct Push {
    voxel_from_local: [f32; 16],
    raster: [f32; 2],
}

/// Size of the push-constant block of both voxelizers.
pub(crate) const VOXELIZE_PUSH_SIZE: u32 = std::mem::size_of::<Push>() as u32;

/// Pushes the constants both voxelizers' vertex shaders take for object `o`: its
/// voxel-from-local matrix (composed in f64) and the raster size.
pub(crate) fn push_object(
    pipeline: &Pipeline,
    cmd: vk::CommandBuffer,
    grid: &SliceGrid,
    o: &GpuObject,
) {
    let (w, h) = grid.raster();
    let m = grid
        .voxel_from_local(o.local_origin)
        .as_mat4()
        .to_cols_array();
    pipeline.push(
        cmd,
        &Push {
            voxel_from_local: m,
            raster: [w as f32, h as f32],
        },
    );
}

/// The second and later overlap layers: XOR-filled into `scratch`, then OR-ed into the slabs.
struct MergeStage {
    scratch: Image,
    pipeline: Pipeline,
    set: DescriptorSet,
}

pub struct VoxelizePass {
    ctx: Arc<Context>,
    grid: SliceGrid,
    pub slabs: Image,
    pipeline: Pipeline,
    merge: Option<MergeStage>,
    /// Open meshes, OR-ed in after layer 0's solids; only when the scene has some.
    surfaces: Option<SurfaceVoxelizer>,
}

impl VoxelizePass {
    /// With one overlap layer no scratch image, merge pipeline or extra pass exists; without
    /// surface objects, no surface pipeline.
    pub fn new(ctx: &Arc<Context>, grid: &SliceGrid, geometry: &SceneGeometry) -> Result<Self> {
        let layers = geometry.layers;
        let (w, h) = grid.raster();
        let n = grid.attachments();
        let slab_desc = |name| ImageDesc {
            name,
            format: SLAB_FORMAT,
            extent: vk::Extent2D {
                width: w,
                height: h,
            },
            layers: n,
            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::STORAGE,
            array: true,
            layer_views: true,
        };
        let slabs = Image::new(ctx, &slab_desc("slicemap slabs"))?;
        let formats = vec![SLAB_FORMAT; n as usize];
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc {
                name: "voxelize",
                vertex: shaders::VOXELIZE_VERT,
                fragment: shaders::VOXELIZE_FRAG[(n - 1) as usize],
                vertex_stride: VERTEX_STRIDE,
                attributes: &[SceneGeometry::position_attribute()],
                color_formats: &formats,
                depth_format: None,
                logic_op: Some(vk::LogicOp::XOR),
                set_layouts: &[],
                push_constant_size: VOXELIZE_PUSH_SIZE,
            },
        )?;
        let merge = if layers > 1 {
            let scratch = Image::new(ctx, &slab_desc("slicemap overlap scratch"))?;
            let set = DescriptorSet::new(
                ctx,
                "voxelize merge",
                vk::ShaderStageFlags::COMPUTE,
                &[vk::DescriptorType::STORAGE_IMAGE; 2],
            )?;
            set.write_image(
                0,
                vk::DescriptorType::STORAGE_IMAGE,
                slabs.view,
                vk::ImageLayout::GENERAL,
            );
            set.write_image(
                1,
                vk::DescriptorType::STORAGE_IMAGE,
                scratch.view,
                vk::ImageLayout::GENERAL,
            );
            let pipeline = Pipeline::compute(
                ctx,
                "voxelize merge",
                shaders::VOXELIZE_MERGE_COMP,
                &[set.layout],
                0,
            )?;
            Some(MergeStage {
                scratch,
                pipeline,
                set,
            })
        } else {
            None
        };
        let surfaces = if geometry
            .objects
            .iter()
            .any(|o| voxelized_as_surface(o.surface, o.thickness, grid))
        {
            Some(SurfaceVoxelizer::new(ctx, grid, geometry)?)
        } else {
            None
        };
        Ok(Self {
            ctx: ctx.clone(),
            grid: *grid,
            slabs,
            pipeline,
            merge,
            surfaces,
        })
    }

    /// Records the voxelization of every object of `geometry`.
    ///
    /// On entry, `prev` is the last access to `slabs` that must finish before they are
    /// overwritten (last frame's repack read, or `Access::Nothing`); the old contents are
    /// discarded. Returns the access the slabs were left in (layout and pending writes), for
    /// the next pass's barrier.
    pub fn record(&self, cmd: vk::CommandBuffer, geometry: &SceneGeometry, prev: Access) -> Access {
        let d = &self.ctx.device;
        // Orders this frame's slab writes after the previous reader; discards old contents.
        barrier::record(
            d,
            cmd,
            &[barrier::image(
                self.slabs.image,
                self.slabs.range(),
                prev,
                Access::ColorAttachmentWrite,
                true,
            )],
            &[],
        );
        self.rasterize(cmd, geometry, &self.slabs, 0);

        let Some(merge) = &self.merge else {
            return Access::ColorAttachmentWrite;
        };
        let mut slabs_access = Access::ColorAttachmentWrite;
        for layer in 1..geometry.layers {
            let scratch = &merge.scratch;
            // The scratch is overwritten: wait for the previous merge's reads of it.
            barrier::record(
                d,
                cmd,
                &[barrier::image(
                    scratch.image,
                    scratch.range(),
                    Access::ComputeStorageRead,
                    Access::ColorAttachmentWrite,
                    true,
                )],
                &[],
            );
            self.rasterize(cmd, geometry, scratch, layer);
            barrier::record(
                d,
                cmd,
                &[
                    // The layer's XOR fill is complete before the merge reads it.
                    barrier::image(
                        scratch.image,
                        scratch.range(),
                        Access::ColorAttachmentWrite,
                        Access::ComputeStorageRead,
                        false,
                    ),
                    // Earlier layers (raster or merge writes) are complete before the OR.
                    barrier::image(
                        self.slabs.image,
                        self.slabs.range(),
                        slabs_access,
                        Access::ComputeStorageReadWrite,
                        false,
                    ),
                ],
                &[],
            );
            let _label = self.ctx.label(cmd, &format!("merge overlap layer {layer}"));
            merge.pipeline.bind(cmd, &[merge.set.set]);
            let (w, h) = self.grid.raster();
            unsafe { d.cmd_dispatch(cmd, w.div_ceil(8), h.div_ceil(8), self.grid.attachments()) };
            slabs_access = Access::ComputeStorageReadWrite;
        }
        slabs_access
    }

    /// XOR-rasterizes the solids of one overlap layer into `target`, cleared first; layer 0
    /// then ORs in the surfaces.
    fn rasterize(
        &self,
        cmd: vk::CommandBuffer,
        geometry: &SceneGeometry,
        target: &Image,
        layer: u32,
    ) {
        let d = &self.ctx.device;
        let _label = self
            .ctx
            .label(cmd, &format!("voxelize overlap layer {layer}"));
        let (w, h) = self.grid.raster();
        let extent = vk::Extent2D {
            width: w,
            height: h,
        };
        let attachments: Vec<_> = target
            .layer_views
            .iter()
            .map(|&view| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(view)
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    .load_op(vk::AttachmentLoadOp::CLEAR)
                    .store_op(vk::AttachmentStoreOp::STORE)
                    .clear_value(vk::ClearValue {
                        color: vk::ClearColorValue { uint32: [0; 4] },
                    })
            })
            .collect();
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&attachments);
        unsafe { d.cmd_begin_rendering(cmd, &info) };
        set_viewport(d, cmd, extent);
        self.pipeline.bind(cmd, &[]);
        geometry.bind(d, cmd);
        for o in geometry.objects.iter().filter(|o| {
            o.layer == layer && !voxelized_as_surface(o.surface, o.thickness, &self.grid)
        }) {
            push_object(&self.pipeline, cmd, &self.grid, o);
            unsafe { d.cmd_draw(cmd, o.vertex_count, 1, o.first_vertex, 0) };
        }
        if let (0, Some(surfaces)) = (layer, &self.surfaces) {
            surfaces.record(cmd, geometry, &self.grid);
        }
        unsafe { d.cmd_end_rendering(cmd) };
    }
}
