//! `VoxelizePass`: the solid slicemap, one geometry pass per overlap layer (Eisemann and
//! Décoret's XOR raster, with an OR merge that turns interpenetrating solids into their union).
//!
//! Target: a slab image from [`VoxelizePass::create_slabs`], a 2D-array RGBA32UI image of
//! `grid.attachments()` layers, the size of the grid's (u, v) raster. Slice s is bit s % 32 of
//! channel (s % 128) / 32 of layer s / 128; it is set when the centre of voxel (i, j, s) lies
//! inside a solid.
//!
//! Meshes are read from the caller's vertex (and index) buffers in place: positions in one of
//! [`POSITION_FORMATS`] at any stride and offset, 16- or 32-bit indices, triangle lists.

use super::slab::{VoxelDraw, SLAB_FORMAT};
use crate::desc::{position_bytes, MeshRef, POSITION_FORMATS};
use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::passes::voxelize_surface::{SurfaceVoxelizer, ThinSolidWidth};
use crate::shaders;
use crate::vk::barrier::{self, Access};
use crate::vk::pipeline::{
    begin_rendering_in, cleared_attachment, loaded_attachment, DescriptorSet, GraphicsDesc,
    Pipeline, PipelineSet, Specialization,
};
use crate::vk::resources::{Image, ImageDesc};
use crate::vk::Context;
use ash::vk;
use std::sync::Arc;

impl MeshRef {
    /// Binds the mesh's vertex buffer at binding 0 with its offset and stride (the pipelines
    /// take the stride as dynamic state).
    pub(crate) fn bind_vertices(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        let stride = [self.vertex_stride as vk::DeviceSize];
        unsafe {
            device.cmd_bind_vertex_buffers2(
                cmd,
                0,
                &[self.vertex_buffer],
                &[self.vertex_offset],
                None,
                Some(&stride),
            )
        };
    }
}

/// A rectangle of the slab images and the draws that fill it: the whole raster for a grid
/// voxelized at once, a scrolled band or one tile of a cascade level's toroidal storage (see
/// [`crate::cascade`]). Each draw's transform maps into the raster's coordinates.
#[derive(Debug, Clone)]
pub struct VoxelRegion {
    /// First texel (u, v) of the rectangle.
    pub offset: [u32; 2],
    /// Texels along u and v.
    pub extent: [u32; 2],
    /// The objects drawn into it.
    pub draws: Vec<VoxelDraw>,
}

impl VoxelRegion {
    fn rect(&self) -> vk::Rect2D {
        vk::Rect2D {
            offset: vk::Offset2D {
                x: self.offset[0] as i32,
                y: self.offset[1] as i32,
            },
            extent: vk::Extent2D {
                width: self.extent[0],
                height: self.extent[1],
            },
        }
    }
}

/// The smallest rectangle around both.
fn around(a: vk::Rect2D, b: vk::Rect2D) -> vk::Rect2D {
    let (x0, y0) = (a.offset.x.min(b.offset.x), a.offset.y.min(b.offset.y));
    let x1 = (a.offset.x + a.extent.width as i32).max(b.offset.x + b.extent.width as i32);
    let y1 = (a.offset.y + a.extent.height as i32).max(b.offset.y + b.extent.height as i32);
    vk::Rect2D {
        offset: vk::Offset2D { x: x0, y: y0 },
        extent: vk::Extent2D {
            width: (x1 - x0) as u32,
            height: (y1 - y0) as u32,
        },
    }
}

/// The merge's push block: the rectangle it ORs.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct MergePush {
    offset: [i32; 2],
    extent: [i32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    voxel_from_local: [f32; 16],
    raster: [f32; 2],
}

/// The second and later overlap layers: XOR-filled into `scratch`, then OR-ed into the target.
/// The pipeline is made with the pass; the scratch image and the targets' sets the first time
/// a frame has more than one layer.
struct MergeStage {
    /// Created the first time objects overlap: the one allocation a frame can make.
    scratch: Option<Image>,
    /// Created with the pass, like every other pipeline.
    pipeline: Pipeline,
    /// The layout the pipeline was made with (every target's set has the same one).
    _layout: DescriptorSet,
    /// One descriptor set per target slab image (static slabs, per-frame slabs).
    sets: Vec<(vk::Image, DescriptorSet)>,
}

impl MergeStage {
    fn set_for(&self, target: &Image) -> Option<&DescriptorSet> {
        self.sets
            .iter()
            .find(|(i, _)| *i == target.handle())
            .map(|(_, s)| s)
    }
}

/// The voxelization pass for one grid: pipelines per position format, created on demand, and
/// the overlap merge stage (with its scratch slab image) once any frame needs it.
pub struct VoxelizePass {
    ctx: Arc<Context>,
    grid: SliceGrid,
    /// One pipeline per position format, created when first needed.
    pipelines: PipelineSet<vk::Format>,
    merge: MergeStage,
    /// Open meshes, OR-ed in after layer 0's solids.
    surfaces: SurfaceVoxelizer,
}

impl VoxelizePass {
    /// Creates the pass for `grid`, with a solid pipeline for every format of
    /// [`POSITION_FORMATS`] and the surface voxelizer's (drawing thin solids `thin_width`
    /// wide), through `cache` (null for none).
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creating a pipeline fails.
    pub fn new(
        ctx: &Arc<Context>,
        grid: &SliceGrid,
        thin_width: ThinSolidWidth,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let layout = DescriptorSet::new(
            ctx,
            "voxelize merge layout",
            vk::ShaderStageFlags::COMPUTE,
            &[vk::DescriptorType::STORAGE_IMAGE; 2],
        )?;
        let pipeline = Pipeline::compute_cached(
            ctx,
            "voxelize merge",
            shaders::VOXELIZE_MERGE_COMP,
            &[layout.layout()],
            std::mem::size_of::<MergePush>() as u32,
            &Specialization::none(),
            cache,
        )?;
        let mut this = Self {
            ctx: ctx.clone(),
            grid: *grid,
            pipelines: PipelineSet::default(),
            merge: MergeStage {
                scratch: None,
                pipeline,
                _layout: layout,
                sets: Vec::new(),
            },
            surfaces: SurfaceVoxelizer::new(ctx, grid, thin_width, cache)?,
        };
        for format in POSITION_FORMATS {
            this.pipeline_for(format, cache)?;
        }
        Ok(this)
    }

    /// Whether the overlap scratch slab image exists (objects overlapped in some frame).
    pub fn has_scratch(&self) -> bool {
        self.merge.scratch.is_some()
    }

    /// Takes the overlap scratch image and the merge sets that point at it (to be destroyed
    /// once the frames that used them completed); the next frame with overlapping objects
    /// creates them again.
    pub fn take_scratch(&mut self) -> Option<(Image, Vec<(vk::Image, DescriptorSet)>)> {
        let scratch = self.merge.scratch.take()?;
        Some((scratch, std::mem::take(&mut self.merge.sets)))
    }

    /// A slab image for this grid (the voxelizer's target and the repack's source).
    pub fn create_slabs(ctx: &Arc<Context>, grid: &SliceGrid, name: &str) -> Result<Image> {
        let (w, h) = grid.raster();
        Image::new(
            ctx,
            &ImageDesc {
                name,
                format: SLAB_FORMAT,
                extent: vk::Extent2D {
                    width: w,
                    height: h,
                },
                layers: grid.attachments(),
                usage: vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::STORAGE,
                array: true,
                layer_views: true,
            },
        )
    }

    /// Creates, outside any recording that depends on it, what `draws` will need beyond the
    /// pipelines: the merge stage with a set for `target` when there are several overlap
    /// layers (the module's own slab images only).
    pub fn prepare(&mut self, regions: &[VoxelRegion], target: &Image) -> Result<()> {
        let overlaps = regions.iter().flat_map(|r| &r.draws).any(|d| d.layer > 0);
        if overlaps && self.merge.set_for(target).is_none() {
            // Every target's set has the merge layout's bindings, so one pipeline serves all.
            let mut set = DescriptorSet::new(
                &self.ctx,
                "voxelize merge",
                vk::ShaderStageFlags::COMPUTE,
                &[vk::DescriptorType::STORAGE_IMAGE; 2],
            )?;
            let scratch = match &mut self.merge.scratch {
                Some(scratch) => scratch,
                empty @ None => empty.insert(Self::create_slabs(
                    &self.ctx,
                    &self.grid,
                    "slicemap overlap scratch",
                )?),
            };
            let storage = vk::DescriptorType::STORAGE_IMAGE;
            set.write_image(0, storage, target.view(), vk::ImageLayout::GENERAL);
            set.write_image(1, storage, scratch.view(), vk::ImageLayout::GENERAL);
            self.merge.sets.push((target.handle(), set));
        }
        Ok(())
    }

    fn pipeline_for(&mut self, format: vk::Format, cache: vk::PipelineCache) -> Result<&Pipeline> {
        if !POSITION_FORMATS.contains(&format) {
            return Err(Error::InvalidArgument(format!(
                "vertex position format {format:?} is not one of {POSITION_FORMATS:?}"
            )));
        }
        let (ctx, n) = (&self.ctx, self.grid.attachments());
        let formats = vec![SLAB_FORMAT; n as usize];
        let attribute = vk::VertexInputAttributeDescription {
            location: 0,
            binding: 0,
            format,
            offset: 0,
        };
        self.pipelines.get_or_create(format, || {
            Pipeline::graphics(
                ctx,
                &GraphicsDesc {
                    name: "voxelize",
                    vertex: shaders::VOXELIZE_VERT,
                    fragment: shaders::VOXELIZE_FRAG[(n - 1) as usize],
                    // Set per draw: the host's meshes have any stride. The static one is the
                    // smallest a position of this format allows, so that a layer that sizes
                    // vertex reads by it (Khronos 1.3.239 does) never reads past a mesh.
                    vertex_stride: position_bytes(format),
                    attributes: &[attribute],
                    color_formats: &formats,
                    depth_format: None,
                    logic_op: Some(vk::LogicOp::XOR),
                    set_layouts: &[],
                    push_constant_size: std::mem::size_of::<Push>() as u32,
                    dynamic_vertex_stride: true,
                    cache,
                    ..Default::default()
                },
            )
        })
    }

    /// Records the voxelization of `regions` into `target` (after [`Self::prepare`] with the
    /// same regions and target): each region's rectangle is cleared and filled with its draws;
    /// texels outside every region keep their contents (all of them are discarded when one
    /// region covers the whole raster).
    ///
    /// On entry, `prev` is the last access to `target` that must finish before it is
    /// overwritten (a previous frame's repack read, or `Access::Nothing`). Returns the access
    /// the target was left in (layout and pending writes), for the next pass's barrier.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        regions: &[VoxelRegion],
        target: &Image,
        prev: Access,
    ) -> Result<Access> {
        let d = &self.ctx.device;
        let (w, h) = self.grid.raster();
        let whole =
            regions.len() == 1 && regions[0].offset == [0, 0] && regions[0].extent == [w, h];
        // Orders this frame's slab writes after the previous reader (and writer: a band keeps
        // the rest); discards old contents when everything is redrawn.
        barrier::record(
            d,
            cmd,
            &[barrier::image(
                target.handle(),
                target.range(),
                prev,
                Access::ColorAttachmentWrite,
                whole,
            )],
            &[],
        );
        self.rasterize(cmd, regions, target, 0)?;
        let layers = regions
            .iter()
            .flat_map(|r| &r.draws)
            .map(|d| d.layer + 1)
            .max()
            .unwrap_or(1);
        if layers == 1 {
            return Ok(Access::ColorAttachmentWrite);
        }
        let merge = &self.merge;
        let scratch = merge
            .scratch
            .as_ref()
            .ok_or_else(|| Error::InvalidArgument("VoxelizePass::prepare was not called".into()))?;
        let set = merge.set_for(target).ok_or_else(|| {
            Error::InvalidArgument("VoxelizePass::prepare was not called for this target".into())
        })?;
        let mut target_access = Access::ColorAttachmentWrite;
        for layer in 1..layers {
            // The scratch is overwritten: wait for the previous merge's reads of it.
            barrier::record(
                d,
                cmd,
                &[barrier::image(
                    scratch.handle(),
                    scratch.range(),
                    Access::ComputeStorageRead,
                    Access::ColorAttachmentWrite,
                    true,
                )],
                &[],
            );
            self.rasterize(cmd, regions, scratch, layer)?;
            barrier::record(
                d,
                cmd,
                &[
                    // The layer's XOR fill is complete before the merge reads it.
                    barrier::image(
                        scratch.handle(),
                        scratch.range(),
                        Access::ColorAttachmentWrite,
                        Access::ComputeStorageRead,
                        false,
                    ),
                    // Earlier layers (raster or merge writes) are complete before the OR.
                    barrier::image(
                        target.handle(),
                        target.range(),
                        target_access,
                        Access::ComputeStorageReadWrite,
                        false,
                    ),
                ],
                &[],
            );
            let _label = self.ctx.label(cmd, &format!("merge overlap layer {layer}"));
            merge.pipeline.bind(cmd, &[set.set()]);
            for region in regions {
                // Regions do not overlap: their ORs touch disjoint texels.
                let push = MergePush {
                    offset: [region.offset[0] as i32, region.offset[1] as i32],
                    extent: [region.extent[0] as i32, region.extent[1] as i32],
                };
                merge.pipeline.push(cmd, &push);
                unsafe {
                    d.cmd_dispatch(
                        cmd,
                        region.extent[0].div_ceil(8),
                        region.extent[1].div_ceil(8),
                        self.grid.attachments(),
                    )
                };
            }
            target_access = Access::ComputeStorageReadWrite;
        }
        Ok(target_access)
    }

    /// XOR-rasterizes the solids of one overlap layer into `region` of `target`, cleared
    /// first; layer 0 then ORs in the surfaces.
    /// Draws overlap layer `layer` of `regions` into `target`'s slab layers, in one rendering
    /// over the rectangle around them: each region's rectangle cleared, then its draws,
    /// scissored to it. The regions are disjoint, and clears, like draws, happen in
    /// rasterization order, so this is one rendering per region without the cost of as many
    /// renderings when a scattered static change makes a hundred of them.
    fn rasterize(
        &self,
        cmd: vk::CommandBuffer,
        regions: &[VoxelRegion],
        target: &Image,
        layer: u32,
    ) -> Result<()> {
        let Some(area) = regions.iter().map(VoxelRegion::rect).reduce(around) else {
            return Ok(());
        };
        let d = &self.ctx.device;
        let _label = self
            .ctx
            .label(cmd, &format!("voxelize overlap layer {layer}"));
        let (w, h) = self.grid.raster();
        let extent = vk::Extent2D {
            width: w,
            height: h,
        };
        let views = target.layer_views();
        let single = regions.len() == 1;
        // One region: cleared as the rendering begins. Several: the rest of the area kept,
        // each region's rectangle cleared.
        let attachments: Vec<_> = views
            .iter()
            .map(|&v| match single {
                true => cleared_attachment(v),
                false => loaded_attachment(v),
            })
            .collect();
        begin_rendering_in(d, cmd, extent, area, &attachments, None);
        if !single {
            let clears: Vec<vk::ClearAttachment> = (0..views.len() as u32)
                .map(|i| vk::ClearAttachment {
                    aspect_mask: vk::ImageAspectFlags::COLOR,
                    color_attachment: i,
                    clear_value: vk::ClearValue {
                        color: vk::ClearColorValue { uint32: [0; 4] },
                    },
                })
                .collect();
            let rects: Vec<vk::ClearRect> = regions
                .iter()
                .map(|r| vk::ClearRect {
                    rect: r.rect(),
                    base_array_layer: 0,
                    layer_count: 1,
                })
                .collect();
            unsafe { d.cmd_clear_attachments(cmd, &clears, &rects) };
        }
        for region in regions {
            if !single {
                unsafe { d.cmd_set_scissor(cmd, 0, &[region.rect()]) };
            }
            let mut bound: Option<vk::Format> = None;
            for draw in region
                .draws
                .iter()
                .filter(|o| o.layer == layer && !o.surface)
            {
                let m = &draw.mesh;
                let pipeline = self.pipelines.get(m.position_format).ok_or_else(|| {
                    Error::InvalidArgument(format!(
                        "vertex position format {:?} is not one of {POSITION_FORMATS:?}",
                        m.position_format
                    ))
                })?;
                if bound != Some(m.position_format) {
                    pipeline.bind(cmd, &[]);
                    bound = Some(m.position_format);
                }
                let push = Push {
                    voxel_from_local: draw.voxel_from_object.as_mat4().to_cols_array(),
                    raster: [w as f32, h as f32],
                };
                pipeline.push(cmd, &push);
                m.bind_vertices(d, cmd);
                unsafe {
                    match m.indices {
                        Some(ix) => {
                            d.cmd_bind_index_buffer(cmd, ix.buffer, ix.offset, ix.index_type);
                            d.cmd_draw_indexed(cmd, m.count, 1, m.first, m.base_vertex, 0);
                        }
                        None => d.cmd_draw(cmd, m.count, 1, m.first, 0),
                    }
                }
            }
            if layer == 0 {
                self.surfaces.record(cmd, &region.draws)?;
            }
        }
        unsafe { d.cmd_end_rendering(cmd) };
        Ok(())
    }
}
