//! Shader modules, pipelines with their layouts, and descriptor sets, each owning its objects.

use super::Context;
use crate::error::{Error, Result, VkContext};
use ash::vk;
use bytemuck::Pod;
use std::sync::Arc;

fn shader_module(ctx: &Context, name: &str, spv: &[u8]) -> Result<vk::ShaderModule> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(spv)).map_err(|e| Error::Io {
        path: name.into(),
        message: e.to_string(),
    })?;
    let m = unsafe {
        ctx.device
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None)
    }
    .vk("vkCreateShaderModule")?;
    ctx.name(m, name);
    Ok(m)
}

/// A shader's specialization constants as one `#[repr(C)]` block whose map entries (constant
/// id, offset, size) are derived from its fields: made by [`specialization_constants!`].
pub trait SpecializationConstants: bytemuck::Pod {
    /// One entry per field.
    const ENTRIES: &'static [vk::SpecializationMapEntry];
}

/// Declares a `#[repr(C)]` block of specialization constants, each field with the
/// `constant_id` its shader declares, and derives its map entries from the fields.
macro_rules! specialization_constants {
    (
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $($(#[$field_meta:meta])* $field:ident: $ty:ty = $id:literal,)*
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name {
            $($(#[$field_meta])* pub $field: $ty,)*
        }

        impl $crate::vk::pipeline::SpecializationConstants for $name {
            const ENTRIES: &'static [ash::vk::SpecializationMapEntry] = &[$(
                ash::vk::SpecializationMapEntry {
                    constant_id: $id,
                    offset: std::mem::offset_of!($name, $field) as u32,
                    size: std::mem::size_of::<$ty>(),
                },
            )*];
        }
    };
}
pub(crate) use specialization_constants;

/// Specialization constants as Vulkan takes them: map entries and the bytes they index.
#[derive(Debug, Clone, Default)]
pub struct Specialization {
    entries: &'static [vk::SpecializationMapEntry],
    bytes: Vec<u8>,
}

impl Specialization {
    /// No constants: the shader's defaults.
    pub fn none() -> Self {
        Self::default()
    }

    /// The constants of `block`.
    pub fn of<T: SpecializationConstants>(block: &T) -> Self {
        Self {
            entries: T::ENTRIES,
            bytes: bytemuck::bytes_of(block).to_vec(),
        }
    }

    fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn info(&self) -> vk::SpecializationInfo<'_> {
        vk::SpecializationInfo::default()
            .map_entries(self.entries)
            .data(&self.bytes)
    }
}

/// A pipeline and its layout.
pub struct Pipeline {
    ctx: Arc<Context>,
    pipeline: vk::Pipeline,
    /// The given set layouts and, with push constants, one range from offset 0.
    layout: vk::PipelineLayout,
    /// GRAPHICS or COMPUTE.
    bind_point: vk::PipelineBindPoint,
    push_stages: vk::ShaderStageFlags,
    push_size: u32,
}

/// What differs between the crate's graphics pipelines.
pub struct GraphicsDesc<'a> {
    /// Debug name of the pipeline, its layout and shader modules.
    pub name: &'a str,
    /// SPIR-V of the vertex shader (entry point `main`).
    pub vertex: &'a [u8],
    /// SPIR-V of the fragment shader (entry point `main`).
    pub fragment: &'a [u8],
    /// Stride of the one vertex binding; 0 for pipelines without vertex input.
    pub vertex_stride: u32,
    /// Vertex attributes of binding 0.
    pub attributes: &'a [vk::VertexInputAttributeDescription],
    /// Colour attachment formats (dynamic rendering).
    pub color_formats: &'a [vk::Format],
    /// Depth attachment format; `Some` also enables depth test and write (GREATER: reversed Z).
    pub depth_format: Option<vk::Format>,
    /// Logic op applied to every colour attachment (the voxelizer's XOR); `None` writes.
    pub logic_op: Option<vk::LogicOp>,
    /// Add each fragment's colour to the attachment's (ONE, ONE): the cascade AO's levels,
    /// each weighted by its share of the pixel, summed in one rendering.
    pub additive_blend: bool,
    /// Descriptor set layouts, set 0 first.
    pub set_layouts: &'a [vk::DescriptorSetLayout],
    /// Bytes of push constants visible to both stages; 0 for none.
    pub push_constant_size: u32,
    /// The vertex stride is set at bind time (`vkCmdBindVertexBuffers2`), for host meshes of
    /// any layout.
    pub dynamic_vertex_stride: bool,
    /// Depth test (with `depth_format`): GREATER for reversed Z, LESS otherwise.
    pub depth_compare: vk::CompareOp,
    /// The host's pipeline cache to create through (null: none).
    pub cache: vk::PipelineCache,
}

impl Default for GraphicsDesc<'_> {
    /// No shaders, no attachments: call sites fill in what they use.
    fn default() -> Self {
        Self {
            name: "",
            vertex: &[],
            fragment: &[],
            vertex_stride: 0,
            attributes: &[],
            color_formats: &[],
            depth_format: None,
            logic_op: None,
            additive_blend: false,
            set_layouts: &[],
            push_constant_size: 0,
            dynamic_vertex_stride: false,
            depth_compare: vk::CompareOp::GREATER,
            cache: vk::PipelineCache::null(),
        }
    }
}

impl Pipeline {
    fn create_layout(
        ctx: &Context,
        name: &str,
        set_layouts: &[vk::DescriptorSetLayout],
        push_size: u32,
        stages: vk::ShaderStageFlags,
    ) -> Result<vk::PipelineLayout> {
        let ranges = [vk::PushConstantRange {
            stage_flags: stages,
            offset: 0,
            size: push_size,
        }];
        let info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(set_layouts)
            .push_constant_ranges(if push_size > 0 { &ranges[..] } else { &[] });
        let layout = unsafe { ctx.device.create_pipeline_layout(&info, None) }
            .vk("vkCreatePipelineLayout")?;
        ctx.name(layout, &format!("{name} layout"));
        Ok(layout)
    }

    /// A compute pipeline from `spv` (entry point `main`) with `push_size` bytes of push
    /// constants and its specialization constants, created through `cache` (null: none).
    ///
    /// # Errors
    /// [`Error::Io`] for SPIR-V that cannot be read; [`Error::Vulkan`] when creation fails.
    pub fn compute_cached(
        ctx: &Arc<Context>,
        name: &str,
        spv: &[u8],
        set_layouts: &[vk::DescriptorSetLayout],
        push_size: u32,
        specialization: &Specialization,
        cache: vk::PipelineCache,
    ) -> Result<Self> {
        let stages = vk::ShaderStageFlags::COMPUTE;
        let layout = Self::create_layout(ctx, name, set_layouts, push_size, stages)?;
        let mut this = Self {
            ctx: ctx.clone(),
            pipeline: vk::Pipeline::null(),
            layout,
            bind_point: vk::PipelineBindPoint::COMPUTE,
            push_stages: stages,
            push_size,
        };
        let module = shader_module(ctx, name, spv)?;
        let specialization_info = specialization.info();
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(stages)
            .module(module)
            .name(c"main");
        let stage = if specialization.is_empty() {
            stage
        } else {
            stage.specialization_info(&specialization_info)
        };
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout)];
        let r = unsafe { ctx.device.create_compute_pipelines(cache, &info, None) };
        unsafe { ctx.device.destroy_shader_module(module, None) };
        this.pipeline = r.map_err(|(_, e)| e).vk("vkCreateComputePipelines")?[0];
        ctx.name(this.pipeline, name);
        Ok(this)
    }

    /// A graphics pipeline for dynamic rendering: triangle lists, no culling, one sample, dynamic
    /// viewport and scissor.
    ///
    /// # Errors
    /// [`Error::Io`] for SPIR-V that cannot be read; [`Error::Vulkan`] when creation fails.
    pub fn graphics(ctx: &Arc<Context>, desc: &GraphicsDesc) -> Result<Self> {
        Self::graphics_specialized(ctx, desc, &Specialization::none())
    }

    /// Like `graphics`, with the fragment shader's specialization constants (quality
    /// parameters such as sample counts, which the compiler can then unroll).
    pub fn graphics_specialized(
        ctx: &Arc<Context>,
        desc: &GraphicsDesc,
        fragment_constants: &Specialization,
    ) -> Result<Self> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = Self::create_layout(
            ctx,
            desc.name,
            desc.set_layouts,
            desc.push_constant_size,
            stages,
        )?;
        let mut this = Self {
            ctx: ctx.clone(),
            pipeline: vk::Pipeline::null(),
            layout,
            bind_point: vk::PipelineBindPoint::GRAPHICS,
            push_stages: stages,
            push_size: desc.push_constant_size,
        };
        let vs = shader_module(ctx, &format!("{} vertex", desc.name), desc.vertex)?;
        let fs = match shader_module(ctx, &format!("{} fragment", desc.name), desc.fragment) {
            Ok(fs) => fs,
            Err(e) => {
                unsafe { ctx.device.destroy_shader_module(vs, None) };
                return Err(e);
            }
        };
        let specialization_info = fragment_constants.info();
        let fragment_stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::FRAGMENT)
            .module(fs)
            .name(c"main");
        let shader_stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vs)
                .name(c"main"),
            if fragment_constants.is_empty() {
                fragment_stage
            } else {
                fragment_stage.specialization_info(&specialization_info)
            },
        ];
        let bindings = [vk::VertexInputBindingDescription {
            binding: 0,
            stride: desc.vertex_stride,
            input_rate: vk::VertexInputRate::VERTEX,
        }];
        let vertex_input = if desc.vertex_stride > 0 {
            vk::PipelineVertexInputStateCreateInfo::default()
                .vertex_binding_descriptions(&bindings)
                .vertex_attribute_descriptions(desc.attributes)
        } else {
            vk::PipelineVertexInputStateCreateInfo::default()
        };
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        // No culling anywhere: the voxelizer needs both faces of every crossing, and the
        // G-buffer must work whatever the mesh's winding.
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(desc.depth_format.is_some())
            .depth_write_enable(desc.depth_format.is_some())
            .depth_compare_op(desc.depth_compare);
        let blend_attachments: Vec<_> = desc
            .color_formats
            .iter()
            .map(|_| {
                let add = vk::BlendFactor::ONE;
                vk::PipelineColorBlendAttachmentState::default()
                    .color_write_mask(vk::ColorComponentFlags::RGBA)
                    .blend_enable(desc.additive_blend)
                    .src_color_blend_factor(add)
                    .dst_color_blend_factor(add)
                    .color_blend_op(vk::BlendOp::ADD)
                    .src_alpha_blend_factor(add)
                    .dst_alpha_blend_factor(add)
                    .alpha_blend_op(vk::BlendOp::ADD)
            })
            .collect();
        let blend = vk::PipelineColorBlendStateCreateInfo::default()
            .logic_op_enable(desc.logic_op.is_some())
            .logic_op(desc.logic_op.unwrap_or(vk::LogicOp::COPY))
            .attachments(&blend_attachments);
        let mut dynamic_states = vec![vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        if desc.dynamic_vertex_stride {
            dynamic_states.push(vk::DynamicState::VERTEX_INPUT_BINDING_STRIDE);
        }
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(desc.color_formats)
            .depth_attachment_format(desc.depth_format.unwrap_or(vk::Format::UNDEFINED));
        let info = [vk::GraphicsPipelineCreateInfo::default()
            .push_next(&mut rendering)
            .stages(&shader_stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout)];
        let r = unsafe {
            ctx.device
                .create_graphics_pipelines(desc.cache, &info, None)
        };
        unsafe {
            ctx.device.destroy_shader_module(vs, None);
            ctx.device.destroy_shader_module(fs, None);
        }
        this.pipeline = r.map_err(|(_, e)| e).vk("vkCreateGraphicsPipelines")?[0];
        ctx.name(this.pipeline, desc.name);
        Ok(this)
    }

    /// Binds the pipeline and, if any, `sets` from set 0.
    pub fn bind(&self, cmd: vk::CommandBuffer, sets: &[vk::DescriptorSet]) {
        let d = &self.ctx.device;
        unsafe {
            d.cmd_bind_pipeline(cmd, self.bind_point, self.pipeline);
            if !sets.is_empty() {
                d.cmd_bind_descriptor_sets(cmd, self.bind_point, self.layout, 0, sets, &[]);
            }
        }
    }

    /// Binds `sets` from set `first` of the pipeline's layout (the pipeline itself is bound by
    /// [`Self::bind`]).
    pub fn bind_sets_at(&self, cmd: vk::CommandBuffer, first: u32, sets: &[vk::DescriptorSet]) {
        unsafe {
            self.ctx.device.cmd_bind_descriptor_sets(
                cmd,
                self.bind_point,
                self.layout,
                first,
                sets,
                &[],
            )
        };
    }

    /// Draws one full-screen triangle with this pipeline into `target` of size `extent`
    /// (colour attachment 0, in COLOR_ATTACHMENT_OPTIMAL, old contents not loaded): an
    /// image-space pass's whole recording.
    pub fn draw_fullscreen<T: Pod>(
        &self,
        cmd: vk::CommandBuffer,
        target: vk::ImageView,
        extent: vk::Extent2D,
        sets: &[vk::DescriptorSet],
        push: &T,
    ) {
        self.draw_fullscreen_with(cmd, &[target], extent, sets, &[], push);
    }

    /// Like [`Self::draw_fullscreen`] into colour attachments 0, 1, ... = `targets`, also
    /// pushing `descriptors` as set 0 (a layout of [`PushDescriptorLayout`]) after binding, in
    /// place of bound sets.
    pub fn draw_fullscreen_with<T: Pod>(
        &self,
        cmd: vk::CommandBuffer,
        targets: &[vk::ImageView],
        extent: vk::Extent2D,
        sets: &[vk::DescriptorSet],
        descriptors: &[Descriptor],
        push: &T,
    ) {
        let d = &self.ctx.device;
        let color: Vec<_> = targets
            .iter()
            .map(|&target| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(target)
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    .load_op(vk::AttachmentLoadOp::DONT_CARE)
                    .store_op(vk::AttachmentStoreOp::STORE)
            })
            .collect();
        begin_rendering(d, cmd, extent, &color, None);
        self.bind(cmd, sets);
        if !descriptors.is_empty() {
            self.push_descriptors(cmd, descriptors);
        }
        self.push(cmd, push);
        unsafe {
            d.cmd_draw(cmd, 3, 1, 0, 0);
            d.cmd_end_rendering(cmd);
        }
    }

    /// Pushes `value` as the push-constant block: a [`Pod`] type (no padding, every byte
    /// initialised) of at most the layout's push-constant size.
    pub fn push<T: Pod>(&self, cmd: vk::CommandBuffer, value: &T) {
        let bytes = bytemuck::bytes_of(value);
        debug_assert!(
            bytes.len() as u32 <= self.push_size,
            "push block larger than its range"
        );
        // The range is clamped to the layout's: a larger block could not be recorded validly.
        let bytes = &bytes[..bytes.len().min(self.push_size as usize)];
        unsafe {
            self.ctx
                .device
                .cmd_push_constants(cmd, self.layout, self.push_stages, 0, bytes)
        };
    }

    /// Pushes `descriptors` (binding i = `descriptors[i]`) as set 0 of this pipeline's layout,
    /// whose set 0 must be a [`PushDescriptorLayout`] of the same types: nothing is cached,
    /// every draw records the views and buffers it reads.
    pub fn push_descriptors(&self, cmd: vk::CommandBuffer, descriptors: &[Descriptor]) {
        let images: Vec<[vk::DescriptorImageInfo; 1]> = descriptors
            .iter()
            .map(|d| match *d {
                Descriptor::SampledImage(view, layout) => [vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: view,
                    image_layout: layout,
                }],
                Descriptor::StorageImage(view) => [vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: view,
                    image_layout: vk::ImageLayout::GENERAL,
                }],
                Descriptor::StorageBuffer(_) | Descriptor::UniformTexelBuffer(_) => {
                    [vk::DescriptorImageInfo::default()]
                }
            })
            .collect();
        let buffers: Vec<[vk::DescriptorBufferInfo; 1]> = descriptors
            .iter()
            .map(|d| match *d {
                Descriptor::StorageBuffer(buffer) => [vk::DescriptorBufferInfo {
                    buffer,
                    offset: 0,
                    range: vk::WHOLE_SIZE,
                }],
                Descriptor::SampledImage(..)
                | Descriptor::UniformTexelBuffer(_)
                | Descriptor::StorageImage(_) => [vk::DescriptorBufferInfo::default()],
            })
            .collect();
        let texel_views: Vec<[vk::BufferView; 1]> = descriptors
            .iter()
            .map(|d| match *d {
                Descriptor::UniformTexelBuffer(view) => [view],
                _ => [vk::BufferView::null()],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = descriptors
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let w = vk::WriteDescriptorSet::default().dst_binding(i as u32);
                match d {
                    Descriptor::UniformTexelBuffer(_) => w
                        .descriptor_type(vk::DescriptorType::UNIFORM_TEXEL_BUFFER)
                        .texel_buffer_view(&texel_views[i]),
                    Descriptor::SampledImage(..) => w
                        .descriptor_type(vk::DescriptorType::COMBINED_IMAGE_SAMPLER)
                        .image_info(&images[i]),
                    Descriptor::StorageImage(_) => w
                        .descriptor_type(vk::DescriptorType::STORAGE_IMAGE)
                        .image_info(&images[i]),
                    Descriptor::StorageBuffer(_) => w
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .buffer_info(&buffers[i]),
                }
            })
            .collect();
        unsafe {
            self.ctx.push_descriptor.cmd_push_descriptor_set(
                cmd,
                self.bind_point,
                self.layout,
                0,
                &writes,
            )
        };
    }
}

/// One binding's resource for [`Pipeline::push_descriptors`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Descriptor {
    /// A combined image sampler (the layout's immutable sampler) of a view seen in a layout.
    SampledImage(vk::ImageView, vk::ImageLayout),
    /// The whole of a storage buffer.
    StorageBuffer(vk::Buffer),
    /// A uniform texel buffer's view.
    UniformTexelBuffer(vk::BufferView),
    /// A storage image view, in GENERAL.
    StorageImage(vk::ImageView),
}

/// A descriptor set layout for push descriptors (VK_KHR_push_descriptor): binding i of type
/// `types[i]`, combined image samplers with one immutable nearest, clamped sampler. No pool and
/// no sets: each draw pushes what it reads ([`Pipeline::push_descriptors`]).
pub struct PushDescriptorLayout {
    ctx: Arc<Context>,
    layout: vk::DescriptorSetLayout,
    sampler: vk::Sampler,
}

impl PushDescriptorLayout {
    /// The layout, visible to `stage`.
    ///
    /// # Errors
    /// [`Error::Vulkan`] when creation fails.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        stage: vk::ShaderStageFlags,
        types: &[vk::DescriptorType],
    ) -> Result<Self> {
        let (layout, sampler) = create_set_layout(
            ctx,
            name,
            stage,
            types,
            vk::DescriptorSetLayoutCreateFlags::PUSH_DESCRIPTOR_KHR,
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            layout,
            sampler,
        })
    }

    /// The set layout (owned: destroyed with `self`), for [`GraphicsDesc::set_layouts`].
    pub fn layout(&self) -> vk::DescriptorSetLayout {
        self.layout
    }
}

impl Drop for PushDescriptorLayout {
    fn drop(&mut self) {
        unsafe {
            self.ctx
                .device
                .destroy_descriptor_set_layout(self.layout, None);
            if self.sampler != vk::Sampler::null() {
                self.ctx.device.destroy_sampler(self.sampler, None);
            }
        }
    }
}

/// A set layout whose binding i has type `types[i]`, and the immutable sampler of its combined
/// image samplers (null without any). On error nothing is left behind.
fn create_set_layout(
    ctx: &Context,
    name: &str,
    stage: vk::ShaderStageFlags,
    types: &[vk::DescriptorType],
    flags: vk::DescriptorSetLayoutCreateFlags,
) -> Result<(vk::DescriptorSetLayout, vk::Sampler)> {
    let d = &ctx.device;
    let mut sampler = vk::Sampler::null();
    if types.contains(&vk::DescriptorType::COMBINED_IMAGE_SAMPLER) {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(vk::Filter::NEAREST)
            .min_filter(vk::Filter::NEAREST)
            .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE);
        sampler = unsafe { d.create_sampler(&info, None) }.vk("vkCreateSampler")?;
        ctx.name(sampler, &format!("{name} sampler"));
    }
    let samplers = [sampler];
    let bindings: Vec<_> = types
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let b = vk::DescriptorSetLayoutBinding::default()
                .binding(i as u32)
                .descriptor_type(*t)
                .descriptor_count(1)
                .stage_flags(stage);
            if *t == vk::DescriptorType::COMBINED_IMAGE_SAMPLER {
                b.immutable_samplers(&samplers)
            } else {
                b
            }
        })
        .collect();
    let layout = unsafe {
        d.create_descriptor_set_layout(
            &vk::DescriptorSetLayoutCreateInfo::default()
                .flags(flags)
                .bindings(&bindings),
            None,
        )
    };
    match layout {
        Ok(layout) => {
            ctx.name(layout, &format!("{name} set layout"));
            Ok((layout, sampler))
        }
        Err(e) => {
            if sampler != vk::Sampler::null() {
                unsafe { d.destroy_sampler(sampler, None) };
            }
            Err(e).vk("vkCreateDescriptorSetLayout")
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        unsafe {
            if self.pipeline != vk::Pipeline::null() {
                self.ctx.device.destroy_pipeline(self.pipeline, None);
            }
            self.ctx.device.destroy_pipeline_layout(self.layout, None);
        }
    }
}

/// The pipelines of one pass that differ by a key (a vertex position format, a normal
/// encoding), each created the first time its key is asked for.
pub struct PipelineSet<K> {
    pipelines: Vec<(K, Pipeline)>,
}

impl<K: Copy + PartialEq> Default for PipelineSet<K> {
    fn default() -> Self {
        Self {
            pipelines: Vec::new(),
        }
    }
}

impl<K: Copy + PartialEq> PipelineSet<K> {
    /// The pipeline of `key`, if it was created.
    pub fn get(&self, key: K) -> Option<&Pipeline> {
        self.pipelines
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, p)| p)
    }

    /// The pipeline of `key`, created by `create` if it is not there yet.
    ///
    /// # Errors
    /// What `create` returns.
    pub fn get_or_create(
        &mut self,
        key: K,
        create: impl FnOnce() -> Result<Pipeline>,
    ) -> Result<&Pipeline> {
        let i = match self.pipelines.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                self.pipelines.push((key, create()?));
                self.pipelines.len() - 1
            }
        };
        Ok(&self.pipelines[i].1)
    }
}

/// Descriptor sets of one layout, with their own pool: [`Self::set`] is the first; a pass that
/// keeps one set per frame slot allocates several (`with_count`), all compatible with one
/// pipeline. Writing takes `&mut self`: a set must not be updated while another thread records
/// it (and, as for any descriptor set, not while a submitted command buffer may read it).
pub struct DescriptorSet {
    ctx: Arc<Context>,
    layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    sets: Vec<vk::DescriptorSet>,
    sampler: vk::Sampler,
}

impl DescriptorSet {
    /// A set whose binding i has type `types[i]`, visible to `stage`. Combined image samplers
    /// use one nearest-filtering, clamped sampler: every lookup in this crate is a texelFetch.
    pub fn new(
        ctx: &Arc<Context>,
        name: &str,
        stage: vk::ShaderStageFlags,
        types: &[vk::DescriptorType],
    ) -> Result<Self> {
        Self::with_count(ctx, name, stage, types, 1)
    }

    /// `count` sets of one layout (one immutable sampler), so that one pipeline binds any.
    pub fn with_count(
        ctx: &Arc<Context>,
        name: &str,
        stage: vk::ShaderStageFlags,
        types: &[vk::DescriptorType],
        count: u32,
    ) -> Result<Self> {
        let d = &ctx.device;
        let count = count.max(1);
        let (layout, sampler) = create_set_layout(
            ctx,
            name,
            stage,
            types,
            vk::DescriptorSetLayoutCreateFlags::empty(),
        )?;
        // From here the struct owns what exists, so an early return frees it in Drop.
        let mut this = Self {
            ctx: ctx.clone(),
            layout,
            pool: vk::DescriptorPool::null(),
            sets: Vec::new(),
            sampler,
        };
        let sizes: Vec<_> = types
            .iter()
            .map(|t| vk::DescriptorPoolSize {
                ty: *t,
                descriptor_count: count,
            })
            .collect();
        this.pool = unsafe {
            d.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(count)
                    .pool_sizes(&sizes),
                None,
            )
        }
        .vk("vkCreateDescriptorPool")?;
        ctx.name(this.pool, &format!("{name} pool"));
        let layouts = vec![this.layout; count as usize];
        this.sets = unsafe {
            d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(this.pool)
                    .set_layouts(&layouts),
            )
        }
        .vk("vkAllocateDescriptorSets")?;
        for (i, set) in this.sets.iter().enumerate() {
            ctx.name(
                *set,
                &if count == 1 {
                    name.to_string()
                } else {
                    format!("{name} {i}")
                },
            );
        }
        Ok(this)
    }

    /// The sets' layout (owned: destroyed with `self`).
    pub fn layout(&self) -> vk::DescriptorSetLayout {
        self.layout
    }

    /// The first set.
    pub fn set(&self) -> vk::DescriptorSet {
        self.sets[0]
    }

    /// Points binding `binding` (of type `ty`) of the first set at `view`, which shaders will
    /// see in `layout`.
    pub fn write_image(
        &mut self,
        binding: u32,
        ty: vk::DescriptorType,
        view: vk::ImageView,
        layout: vk::ImageLayout,
    ) {
        self.write_image_at(0, binding, ty, view, layout);
    }

    /// Like [`Self::write_image`], for set `index`.
    pub fn write_image_at(
        &mut self,
        index: usize,
        binding: u32,
        ty: vk::DescriptorType,
        view: vk::ImageView,
        layout: vk::ImageLayout,
    ) {
        let info = [vk::DescriptorImageInfo {
            sampler: vk::Sampler::null(),
            image_view: view,
            image_layout: layout,
        }];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.sets[index])
            .dst_binding(binding)
            .descriptor_type(ty)
            .image_info(&info);
        unsafe { self.ctx.device.update_descriptor_sets(&[write], &[]) };
    }

    /// Points binding `binding` (a uniform buffer) of set `index` at `range` bytes of
    /// `buffer` from `offset`.
    pub fn write_uniform_buffer_at(
        &mut self,
        index: usize,
        binding: u32,
        buffer: vk::Buffer,
        offset: vk::DeviceSize,
        range: vk::DeviceSize,
    ) {
        let info = [vk::DescriptorBufferInfo {
            buffer,
            offset,
            range,
        }];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.sets[index])
            .dst_binding(binding)
            .descriptor_type(vk::DescriptorType::UNIFORM_BUFFER)
            .buffer_info(&info);
        unsafe { self.ctx.device.update_descriptor_sets(&[write], &[]) };
    }

    /// Points binding `binding` (a uniform texel buffer) of set `index` at `view`.
    pub fn write_texel_buffer_at(&mut self, index: usize, binding: u32, view: vk::BufferView) {
        let views = [view];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.sets[index])
            .dst_binding(binding)
            .descriptor_type(vk::DescriptorType::UNIFORM_TEXEL_BUFFER)
            .texel_buffer_view(&views);
        unsafe { self.ctx.device.update_descriptor_sets(&[write], &[]) };
    }

    /// The set `index`.
    pub fn set_at(&self, index: usize) -> vk::DescriptorSet {
        self.sets[index]
    }

    /// Points binding `binding` (a storage buffer) of the first set at the whole of `buffer`.
    pub fn write_storage_buffer(&mut self, binding: u32, buffer: vk::Buffer) {
        self.write_storage_buffer_at(0, binding, buffer);
    }

    /// Like [`Self::write_storage_buffer`], for set `index`.
    pub fn write_storage_buffer_at(&mut self, index: usize, binding: u32, buffer: vk::Buffer) {
        let info = [vk::DescriptorBufferInfo {
            buffer,
            offset: 0,
            range: vk::WHOLE_SIZE,
        }];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.sets[index])
            .dst_binding(binding)
            .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
            .buffer_info(&info);
        unsafe { self.ctx.device.update_descriptor_sets(&[write], &[]) };
    }
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        let d = &self.ctx.device;
        unsafe {
            // Destroying the pool frees the set.
            d.destroy_descriptor_pool(self.pool, None);
            d.destroy_descriptor_set_layout(self.layout, None);
            if self.sampler != vk::Sampler::null() {
                d.destroy_sampler(self.sampler, None);
            }
        }
    }
}

/// Begins dynamic rendering over the whole of `extent` into `colors` (and `depth`), one layer,
/// with the viewport and scissor set to it: every pass's rendering starts here.
pub fn begin_rendering(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    extent: vk::Extent2D,
    colors: &[vk::RenderingAttachmentInfo],
    depth: Option<&vk::RenderingAttachmentInfo>,
) {
    let whole = vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent,
    };
    begin_rendering_in(device, cmd, extent, whole, colors, depth);
}

/// Like [`begin_rendering`] over `area` only (load and store ops, and the scissor), with the
/// viewport still the whole of `extent`: a part of the attachments is redrawn, the rest kept.
pub fn begin_rendering_in(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    extent: vk::Extent2D,
    area: vk::Rect2D,
    colors: &[vk::RenderingAttachmentInfo],
    depth: Option<&vk::RenderingAttachmentInfo>,
) {
    let mut info = vk::RenderingInfo::default()
        .render_area(area)
        .layer_count(1)
        .color_attachments(colors);
    if let Some(depth) = depth {
        info = info.depth_attachment(depth);
    }
    unsafe { device.cmd_begin_rendering(cmd, &info) };
    set_viewport(device, cmd, extent);
    unsafe { device.cmd_set_scissor(cmd, 0, &[area]) };
}

/// A colour attachment of `view` in COLOR_ATTACHMENT_OPTIMAL, cleared to zero (every
/// format's zero: the bits are the same for UINT and float clears) and stored.
pub fn cleared_attachment(view: vk::ImageView) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(vk::ClearValue {
            color: vk::ClearColorValue { uint32: [0; 4] },
        })
}

/// A colour attachment of `view` in COLOR_ATTACHMENT_OPTIMAL, loaded and stored: a rendering
/// that redraws parts of it keeps the rest.
pub fn loaded_attachment(view: vk::ImageView) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::LOAD)
        .store_op(vk::AttachmentStoreOp::STORE)
}

/// Sets the viewport and scissor to the whole of `extent` (both are dynamic state).
pub fn set_viewport(device: &ash::Device, cmd: vk::CommandBuffer, extent: vk::Extent2D) {
    let viewport = vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: extent.width as f32,
        height: extent.height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    let scissor = vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent,
    };
    unsafe {
        device.cmd_set_viewport(cmd, 0, &[viewport]);
        device.cmd_set_scissor(cmd, 0, &[scissor]);
    }
}
