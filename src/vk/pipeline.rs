//! Shader modules, pipelines with their layouts, and descriptor sets, each owning its objects.

use super::Context;
use crate::error::{Error, Result, VkContext};
use ash::vk;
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

/// A pipeline and its layout.
pub struct Pipeline {
    ctx: Arc<Context>,
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    pub bind_point: vk::PipelineBindPoint,
    push_stages: vk::ShaderStageFlags,
}

/// What differs between the crate's graphics pipelines.
pub struct GraphicsDesc<'a> {
    pub name: &'a str,
    pub vertex: &'a [u8],
    pub fragment: &'a [u8],
    /// Stride of the one vertex binding; 0 for pipelines without vertex input.
    pub vertex_stride: u32,
    pub attributes: &'a [vk::VertexInputAttributeDescription],
    pub color_formats: &'a [vk::Format],
    pub depth_format: Option<vk::Format>,
    /// Logic op applied to every colour attachment (the voxelizer's XOR); `None` writes.
    pub logic_op: Option<vk::LogicOp>,
    pub set_layouts: &'a [vk::DescriptorSetLayout],
    pub push_constant_size: u32,
}

impl Pipeline {
    fn layout(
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

    pub fn compute(
        ctx: &Arc<Context>,
        name: &str,
        spv: &[u8],
        set_layouts: &[vk::DescriptorSetLayout],
        push_size: u32,
    ) -> Result<Self> {
        let stages = vk::ShaderStageFlags::COMPUTE;
        let layout = Self::layout(ctx, name, set_layouts, push_size, stages)?;
        let mut this = Self {
            ctx: ctx.clone(),
            pipeline: vk::Pipeline::null(),
            layout,
            bind_point: vk::PipelineBindPoint::COMPUTE,
            push_stages: stages,
        };
        let module = shader_module(ctx, name, spv)?;
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(stages)
            .module(module)
            .name(c"main");
        let info = [vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout)];
        let r = unsafe {
            ctx.device
                .create_compute_pipelines(vk::PipelineCache::null(), &info, None)
        };
        unsafe { ctx.device.destroy_shader_module(module, None) };
        this.pipeline = r.map_err(|(_, e)| e).vk("vkCreateComputePipelines")?[0];
        ctx.name(this.pipeline, name);
        Ok(this)
    }

    pub fn graphics(ctx: &Arc<Context>, desc: &GraphicsDesc) -> Result<Self> {
        Self::graphics_specialized(ctx, desc, &[])
    }

    /// Like `graphics`, with the fragment shader's specialization constants: constant id `i`
    /// takes `fragment_constants[i]` (32-bit each: quality parameters such as sample counts,
    /// which the compiler can then unroll).
    pub fn graphics_specialized(
        ctx: &Arc<Context>,
        desc: &GraphicsDesc,
        fragment_constants: &[u32],
    ) -> Result<Self> {
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = Self::layout(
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
        };
        let vs = shader_module(ctx, &format!("{} vertex", desc.name), desc.vertex)?;
        let fs = match shader_module(ctx, &format!("{} fragment", desc.name), desc.fragment) {
            Ok(fs) => fs,
            Err(e) => {
                unsafe { ctx.device.destroy_shader_module(vs, None) };
                return Err(e);
            }
        };
        let entries: Vec<vk::SpecializationMapEntry> = (0..fragment_constants.len() as u32)
            .map(|i| vk::SpecializationMapEntry {
                constant_id: i,
                offset: 4 * i,
                size: 4,
            })
            .collect();
        let constant_bytes: Vec<u8> = fragment_constants
            .iter()
            .flat_map(|c| c.to_ne_bytes())
            .collect();
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(&constant_bytes);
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
                fragment_stage.specialization_info(&specialization)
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
        // Reversed-Z: larger depth is nearer.
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(desc.depth_format.is_some())
            .depth_write_enable(desc.depth_format.is_some())
            .depth_compare_op(vk::CompareOp::GREATER);
        let blend_attachments: Vec<_> = desc
            .color_formats
            .iter()
            .map(|_| {
                vk::PipelineColorBlendAttachmentState::default()
                    .color_write_mask(vk::ColorComponentFlags::RGBA)
            })
            .collect();
        let blend = vk::PipelineColorBlendStateCreateInfo::default()
            .logic_op_enable(desc.logic_op.is_some())
            .logic_op(desc.logic_op.unwrap_or(vk::LogicOp::COPY))
            .attachments(&blend_attachments);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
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
                .create_graphics_pipelines(vk::PipelineCache::null(), &info, None)
        };
        unsafe {
            ctx.device.destroy_shader_module(vs, None);
            ctx.device.destroy_shader_module(fs, None);
        }
        this.pipeline = r.map_err(|(_, e)| e).vk("vkCreateGraphicsPipelines")?[0];
        ctx.name(this.pipeline, desc.name);
        Ok(this)
    }

    pub fn bind(&self, cmd: vk::CommandBuffer, sets: &[vk::DescriptorSet]) {
        let d = &self.ctx.device;
        unsafe {
            d.cmd_bind_pipeline(cmd, self.bind_point, self.pipeline);
            if !sets.is_empty() {
                d.cmd_bind_descriptor_sets(cmd, self.bind_point, self.layout, 0, sets, &[]);
            }
        }
    }

    /// Draws one full-screen triangle with this pipeline into `target` of size `extent`
    /// (colour attachment 0, in COLOR_ATTACHMENT_OPTIMAL, old contents not loaded): an
    /// image-space pass's whole recording.
    pub fn draw_fullscreen<T: Copy>(
        &self,
        cmd: vk::CommandBuffer,
        target: vk::ImageView,
        extent: vk::Extent2D,
        sets: &[vk::DescriptorSet],
        push: &T,
    ) {
        let d = &self.ctx.device;
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(target)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::DONT_CARE)
            .store_op(vk::AttachmentStoreOp::STORE)];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&color);
        unsafe { d.cmd_begin_rendering(cmd, &info) };
        set_viewport(d, cmd, extent);
        self.bind(cmd, sets);
        self.push(cmd, push);
        unsafe {
            d.cmd_draw(cmd, 3, 1, 0, 0);
            d.cmd_end_rendering(cmd);
        }
    }

    /// Pushes a `#[repr(C)]` value as the push-constant block.
    pub fn push<T: Copy>(&self, cmd: vk::CommandBuffer, value: &T) {
        // SAFETY: T is plain data (Copy, repr(C) at the call sites); viewed as bytes only.
        let bytes = unsafe {
            std::slice::from_raw_parts(value as *const T as *const u8, std::mem::size_of::<T>())
        };
        unsafe {
            self.ctx
                .device
                .cmd_push_constants(cmd, self.layout, self.push_stages, 0, bytes)
        };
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

/// One descriptor set with its own layout and pool (each pass binds one set).
pub struct DescriptorSet {
    ctx: Arc<Context>,
    pub layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    pub set: vk::DescriptorSet,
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
        let d = &ctx.device;
        let mut this = Self {
            ctx: ctx.clone(),
            layout: vk::DescriptorSetLayout::null(),
            pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            sampler: vk::Sampler::null(),
        };
        if types.contains(&vk::DescriptorType::COMBINED_IMAGE_SAMPLER) {
            let info = vk::SamplerCreateInfo::default()
                .mag_filter(vk::Filter::NEAREST)
                .min_filter(vk::Filter::NEAREST)
                .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
                .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE);
            this.sampler = unsafe { d.create_sampler(&info, None) }.vk("vkCreateSampler")?;
            ctx.name(this.sampler, &format!("{name} sampler"));
        }
        let samplers = [this.sampler];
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
        this.layout = unsafe {
            d.create_descriptor_set_layout(
                &vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings),
                None,
            )
        }
        .vk("vkCreateDescriptorSetLayout")?;
        ctx.name(this.layout, &format!("{name} set layout"));
        let sizes: Vec<_> = types
            .iter()
            .map(|t| vk::DescriptorPoolSize {
                ty: *t,
                descriptor_count: 1,
            })
            .collect();
        this.pool = unsafe {
            d.create_descriptor_pool(
                &vk::DescriptorPoolCreateInfo::default()
                    .max_sets(1)
                    .pool_sizes(&sizes),
                None,
            )
        }
        .vk("vkCreateDescriptorPool")?;
        ctx.name(this.pool, &format!("{name} pool"));
        let layouts = [this.layout];
        this.set = unsafe {
            d.allocate_descriptor_sets(
                &vk::DescriptorSetAllocateInfo::default()
                    .descriptor_pool(this.pool)
                    .set_layouts(&layouts),
            )
        }
        .vk("vkAllocateDescriptorSets")?[0];
        ctx.name(this.set, name);
        Ok(this)
    }

    /// Points binding `binding` (of type `ty`) at `view`, which shaders will see in `layout`.
    pub fn write_image(
        &self,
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
            .dst_set(self.set)
            .dst_binding(binding)
            .descriptor_type(ty)
            .image_info(&info);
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
