//! `AoPass`: volumetric AO per pixel from a depth and a normal image and the repacked slicemap
//! (see `glsl/ao.frag` for the estimator). Output: R8_UNORM or R16_UNORM, 1 = unoccluded.

use crate::error::{Error, Result};
use crate::grid::SliceGrid;
use crate::shaders;
use crate::vk::pipeline::{DescriptorSet, GraphicsDesc, Pipeline, PipelineSet};
use crate::vk::Context;
use ash::vk;
use glam::{DMat3, DMat4};
use std::cell::Cell;
use std::sync::Arc;

/// Output formats the AO pass writes.
pub const AO_FORMATS: [vk::Format; 2] = [vk::Format::R8_UNORM, vk::Format::R16_UNORM];

/// Lift of the tangent sphere's centre beyond R, in voxels: half a voxel keeps the filled
/// voxels of the shaded surface itself out of the sphere; 1/256 more absorbs depth
/// reconstruction error.
pub const SURFACE_OFFSET_VOXELS: f32 = 0.5 + 1.0 / 256.0;

/// How the normal image stores a normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalEncoding {
    /// xyz hold the unit normal in [-1, 1] (float or SNORM formats, e.g. RGBA16F).
    #[default]
    Xyz,
    /// xyz hold n * 0.5 + 0.5 (UNORM formats, e.g. RGBA8 or A2B10G10R10).
    XyzUnorm,
    /// xy hold the octahedral encoding of the normal in [-1, 1] (e.g. RG16_SNORM or RG16F).
    Octahedral,
}

/// Which space the normal image's normals are in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormalSpace {
    /// World-space normals.
    #[default]
    World,
    /// The camera's view space (the `view` matrix of [`AoInputs`]).
    View,
}

/// One frame's inputs, all the host's.
#[derive(Debug, Clone, Copy)]
pub struct AoInputs {
    /// A view of the depth aspect of the host's depth image (D16, D24S8, D32, D32S8: any
    /// format the device can sample), in `depth_layout`.
    pub depth: vk::ImageView,
    /// DEPTH_READ_ONLY_OPTIMAL, DEPTH_STENCIL_READ_ONLY_OPTIMAL, SHADER_READ_ONLY_OPTIMAL or
    /// GENERAL.
    pub depth_layout: vk::ImageLayout,
    /// A view of the host's normal image (colour, any samplable format matching
    /// `normal_encoding`), in `normal_layout`.
    pub normal: vk::ImageView,
    /// SHADER_READ_ONLY_OPTIMAL or GENERAL.
    pub normal_layout: vk::ImageLayout,
    /// How the normal image stores normals.
    pub normal_encoding: NormalEncoding,
    /// Which space the normals are in.
    pub normal_space: NormalSpace,
    /// World to view, in f64 (engines keep camera matrices relative to a nearby origin; give the
    /// true world transform here: the module composes it with the grid in f64).
    pub view: DMat4,
    /// View to clip: any invertible projection, reversed Z and infinite far planes included.
    pub projection: DMat4,
    /// True when the depth buffer is cleared to 0 and nearer is larger (reversed Z).
    pub reversed_z: bool,
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Push {
    voxel_from_ndc: [f32; 16],
    grid_from_normal: [[f32; 4]; 3],
    radius: f32,
    offset: f32,
    far_depth: f32,
}

/// The views and layouts a slot's descriptor set was last written with: a set is rewritten
/// only when the host hands in others.
type Written = Cell<Option<([vk::ImageView; 3], [vk::ImageLayout; 2])>>;

/// The AO pass: one full-screen triangle per frame writing [`AO_FORMATS`] texels, 1 =
/// unoccluded (and 1 where the depth image holds the far value, i.e. no geometry). Keeps one
/// descriptor set per frame slot.
pub struct AoPass {
    ctx: Arc<Context>,
    /// Size of the target and of the host's depth and normal images, in pixels.
    pub extent: vk::Extent2D,
    /// Format of the target: one of [`AO_FORMATS`].
    pub format: vk::Format,
    /// R in voxels.
    voxels_per_radius: f32,
    /// One pipeline per normal encoding (a specialization constant), created when first used.
    pipelines: PipelineSet<NormalEncoding>,
    /// One set per frame slot.
    sets: DescriptorSet,
    written: Vec<Written>,
}

impl AoPass {
    /// Creates the pass for targets of `extent` and `format`, with `slots` descriptor sets (at
    /// least one) and a tangent sphere of `voxels_per_radius` voxels.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] when `format` is not one of [`AO_FORMATS`]; [`Error::Vulkan`]
    /// when creating an object fails.
    pub fn new(
        ctx: &Arc<Context>,
        extent: vk::Extent2D,
        format: vk::Format,
        slots: usize,
        voxels_per_radius: f32,
    ) -> Result<Self> {
        if !AO_FORMATS.contains(&format) {
            return Err(Error::InvalidArgument(format!(
                "AO output format {format:?} is not one of {AO_FORMATS:?}"
            )));
        }
        let slots = slots.max(1);
        let sets = DescriptorSet::with_count(
            ctx,
            "ao slot",
            vk::ShaderStageFlags::FRAGMENT,
            &[vk::DescriptorType::COMBINED_IMAGE_SAMPLER; 3],
            slots as u32,
        )?;
        let written = (0..slots).map(|_| Cell::new(None)).collect();
        let mut this = Self {
            ctx: ctx.clone(),
            extent,
            format,
            voxels_per_radius,
            pipelines: PipelineSet::default(),
            sets,
            written,
        };
        this.pipeline_for(NormalEncoding::Xyz)?;
        Ok(this)
    }

    fn pipeline_for(&mut self, encoding: NormalEncoding) -> Result<&Pipeline> {
        let constant = match encoding {
            NormalEncoding::Xyz => 0,
            NormalEncoding::XyzUnorm => 1,
            NormalEncoding::Octahedral => 2,
        };
        let (ctx, format, layout) = (&self.ctx, self.format, self.sets.layout);
        self.pipelines.get_or_create(encoding, || {
            Pipeline::graphics_specialized(
                ctx,
                &GraphicsDesc {
                    name: "ao",
                    vertex: shaders::AO_VERT,
                    fragment: shaders::AO_FRAG,
                    color_formats: &[format],
                    set_layouts: &[layout],
                    push_constant_size: std::mem::size_of::<Push>() as u32,
                    ..Default::default()
                },
                &[constant],
            )
        })
    }

    /// Records the AO of one frame into `target` (a view of an image of this pass's format and
    /// extent).
    ///
    /// Expects the depth and normal images in the layouts `inputs` gives, their writes made
    /// visible to fragment-shader reads; the slicemap (`bytes`) sampled in GENERAL; `target`
    /// writable as a colour attachment (COLOR_ATTACHMENT_OPTIMAL). The slot's previous frame
    /// must have completed (its descriptor set may be rewritten).
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        slot: usize,
        grid: &SliceGrid,
        inputs: &AoInputs,
        bytes: vk::ImageView,
        target: vk::ImageView,
    ) -> Result<()> {
        let written = self
            .written
            .get(slot)
            .ok_or_else(|| Error::InvalidArgument(format!("frame slot {slot} out of range")))?;
        let key = (
            [inputs.depth, inputs.normal, bytes],
            [inputs.depth_layout, inputs.normal_layout],
        );
        if written.get() != Some(key) {
            let sampled = vk::DescriptorType::COMBINED_IMAGE_SAMPLER;
            let set = &self.sets;
            set.write_image_at(slot, 0, sampled, inputs.depth, inputs.depth_layout);
            set.write_image_at(slot, 1, sampled, inputs.normal, inputs.normal_layout);
            set.write_image_at(slot, 2, sampled, bytes, vk::ImageLayout::GENERAL);
            written.set(Some(key));
        }
        // The product of the two inverses: inverting projection * view directly loses the
        // digits of a small scene far from the world origin.
        let world_from_ndc = inputs.view.inverse() * inputs.projection.inverse();
        if !world_from_ndc.is_finite() {
            return Err(Error::InvalidArgument(
                "the view-projection matrix is not invertible".into(),
            ));
        }
        let permutation = DMat3::from_mat4(grid.voxel_from_world()) * grid.voxel;
        let grid_from_normal = match inputs.normal_space {
            NormalSpace::World => permutation,
            NormalSpace::View => permutation * DMat3::from_mat4(inputs.view).inverse(),
        };
        let g = grid_from_normal.as_mat3();
        let col = |c: glam::Vec3| [c.x, c.y, c.z, 0.0];
        let push = Push {
            voxel_from_ndc: (grid.voxel_from_world() * world_from_ndc)
                .as_mat4()
                .to_cols_array(),
            grid_from_normal: [col(g.x_axis), col(g.y_axis), col(g.z_axis)],
            radius: self.voxels_per_radius,
            offset: SURFACE_OFFSET_VOXELS,
            far_depth: if inputs.reversed_z { 0.0 } else { 1.0 },
        };

        let (set, extent) = (self.sets.sets[slot], self.extent);
        let pipeline = self.pipeline_for(inputs.normal_encoding)?;
        pipeline.draw_fullscreen(cmd, target, extent, &[set], &push);
        Ok(())
    }
}
