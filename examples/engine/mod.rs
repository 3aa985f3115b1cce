//! The host engine that examples/core_host.rs and examples/forward_query.rs share, on
//! slicemap-ao's core alone and naming only the crate root: its own instance (with
//! `--validate`, the Khronos validation layer with synchronization validation, and a messenger
//! that counts its messages), a device the example makes, gpu-allocator, buffers, images and
//! graphics pipelines, frame slots (command buffer, fence, G-buffer), the G-buffer pass
//! (dynamic rendering, reversed-Z D32 depth, RGBA16F world normals), the image states its
//! barriers move between, and the scene: a slab with three boxes, one of them moving, whose
//! vertex buffer the host draws and the module reads in place.

use glam::{DMat4, DVec3, DVec4};
use slicemap_ao::ash::{self, vk};
use slicemap_ao::gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use slicemap_ao::gpu_allocator::MemoryLocation;
use slicemap_ao::{
    Aabb, AoInputs, AoModule, Context, EnabledFeatures, Error, HostDevice, MeshRef, ModuleDesc,
    Motion, NormalEncoding, NormalSpace, ObjectDesc, ObjectId, Result, REQUIRED_FEATURES,
};
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

pub const WIDTH: u32 = 256;
pub const HEIGHT: u32 = 256;
pub const FRAMES: u32 = 60;
pub const SLOTS: usize = 2;
/// The instance's `apiVersion`, which `HostDevice` must be told.
const API_VERSION: u32 = vk::API_VERSION_1_3;
const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
const NORMAL_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;

const GBUFFER_VERT: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/core_gbuffer_vert.spv"));
const GBUFFER_FRAG: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/core_gbuffer_frag.spv"));

/// Warnings and errors from the validation layer (or the loader): the run fails on any.
static VALIDATION_MESSAGES: AtomicU32 = AtomicU32::new(0);

unsafe extern "system" fn on_validation_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user_data: *mut c_void,
) -> vk::Bool32 {
    let n = VALIDATION_MESSAGES.fetch_add(1, Ordering::Relaxed) + 1;
    // SAFETY: the layer passes valid callback data and NUL-terminated strings, or null.
    let text = unsafe { data.as_ref() }
        .filter(|d| !d.p_message.is_null())
        .map(|d| unsafe { CStr::from_ptr(d.p_message) }.to_string_lossy());
    if n <= 20 {
        eprintln!("validation {severity:?}: {}", text.unwrap_or_default());
    }
    vk::FALSE
}

fn messenger_info() -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(on_validation_message))
}

/// Whether the command line asks for `--validate`, the only argument `example` takes; exits 2
/// on any other.
pub fn validate_arg(example: &str) -> bool {
    let mut validate = false;
    for arg in std::env::args().skip(1) {
        match arg.as_str() {
            "--validate" => validate = true,
            other => {
                eprintln!("error: unknown argument {other:?} (usage: {example} [--validate])");
                std::process::exit(2);
            }
        }
    }
    validate
}

/// The run's result, or exit 1 with its error.
pub fn or_exit<T>(run: Result<T>) -> T {
    run.unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(1);
    })
}

/// Prints the count of validation messages and exits 1 on any, else on the example's check
/// `failure`. Called once everything is destroyed: messages of the vkDestroy* calls count too.
pub fn finish(validate: bool, failure: Option<String>) {
    let messages = VALIDATION_MESSAGES.load(Ordering::Relaxed);
    if validate {
        println!("validation: {messages} messages");
    } else {
        println!("validation: off (pass --validate)");
    }
    let failure = match messages {
        0 => failure,
        _ => Some(format!("{messages} validation messages")),
    };
    if let Some(f) = failure {
        eprintln!("error: {f}");
        std::process::exit(1);
    }
}

/// Names the failed Vulkan call in the crate's error type.
pub trait VkCall<T> {
    fn vk(self, call: &'static str) -> Result<T>;
}

impl<T> VkCall<T> for std::result::Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> Result<T> {
        self.map_err(|result| Error::Vulkan { call, result })
    }
}

/// The instance and its messenger: dropped after everything made from them.
struct HostInstance {
    entry: ash::Entry,
    instance: ash::Instance,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
}

impl Drop for HostInstance {
    fn drop(&mut self) {
        unsafe {
            if let Some((d, m)) = self.messenger.take() {
                d.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

impl HostInstance {
    fn new(app_name: &CStr, validate: bool) -> Result<Self> {
        // SAFETY: the system loader, loaded once and never unloaded while in use.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let app = vk::ApplicationInfo::default()
            .application_name(app_name)
            .api_version(API_VERSION);
        let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
        let extensions = [
            ash::ext::debug_utils::NAME.as_ptr(),
            ash::ext::validation_features::NAME.as_ptr(),
        ];
        let sync = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync);
        // Chained into vkCreateInstance too: messages of instance creation and destruction count.
        let mut chained = messenger_info();
        let mut info = vk::InstanceCreateInfo::default().application_info(&app);
        if validate {
            info = info
                .enabled_layer_names(&layers)
                .enabled_extension_names(&extensions)
                .push_next(&mut features)
                .push_next(&mut chained);
        }
        let instance = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;
        let mut host = Self {
            entry,
            instance,
            messenger: None,
        };
        if validate {
            let d = ash::ext::debug_utils::Instance::new(&host.entry, &host.instance);
            let m = unsafe { d.create_debug_utils_messenger(&messenger_info(), None) }
                .vk("vkCreateDebugUtilsMessengerEXT")?;
            host.messenger = Some((d, m));
        }
        Ok(host)
    }
}

/// Makes the host's device with one queue of a family and says what it enabled:
/// `slicemap_ao::create_device` (exactly the module's features and extension), or an
/// example's own vkCreateDevice with features of its own besides `REQUIRED_FEATURES`.
pub type CreateDevice =
    fn(&ash::Instance, vk::PhysicalDevice, u32) -> Result<(ash::Device, EnabledFeatures)>;

/// A Vulkan object the host made through its device; `Host` destroys them newest first.
pub enum Owned {
    Buffer(vk::Buffer, Allocation),
    Image(vk::Image, Allocation),
    View(vk::ImageView),
    // Only forward_query makes one (its particle buffer's push-descriptor set).
    #[allow(dead_code)]
    SetLayout(vk::DescriptorSetLayout),
    PipelineLayout(vk::PipelineLayout),
    Pipeline(vk::Pipeline),
    CommandPool(vk::CommandPool),
    Fence(vk::Fence),
}

/// The host engine's device, queue, allocator, objects and G-buffer pipeline.
pub struct Host {
    pub physical_device: vk::PhysicalDevice,
    pub queue_family: u32,
    pub queue: vk::Queue,
    pub device: ash::Device,
    /// What the device was created with, for `HostDevice::enabled`.
    enabled: EnabledFeatures,
    /// Whether the instance has the debug utils (with `--validate`).
    debug_utils: bool,
    allocator: Option<Arc<Mutex<Allocator>>>,
    owned: Vec<Owned>,
    /// Layout and pipeline of the G-buffer pass.
    gbuffer: (vk::PipelineLayout, vk::Pipeline),
    /// Last field: dropped after `Drop::drop` destroyed the device.
    instance: HostInstance,
}

impl Drop for Host {
    fn drop(&mut self) {
        unsafe {
            // Also after an early error: nothing may still be executing.
            let _ = self.device.device_wait_idle();
            let allocator = self.allocator.take();
            let free = |a: Allocation| {
                if let Some(al) = &allocator {
                    let _ = al.lock().unwrap_or_else(|e| e.into_inner()).free(a);
                }
            };
            let d = &self.device;
            while let Some(o) = self.owned.pop() {
                match o {
                    Owned::Buffer(b, a) => {
                        d.destroy_buffer(b, None);
                        free(a);
                    }
                    Owned::Image(i, a) => {
                        d.destroy_image(i, None);
                        free(a);
                    }
                    Owned::View(v) => d.destroy_image_view(v, None),
                    Owned::SetLayout(l) => d.destroy_descriptor_set_layout(l, None),
                    Owned::PipelineLayout(l) => d.destroy_pipeline_layout(l, None),
                    Owned::Pipeline(p) => d.destroy_pipeline(p, None),
                    Owned::CommandPool(p) => d.destroy_command_pool(p, None),
                    Owned::Fence(f) => d.destroy_fence(f, None),
                }
            }
            // The allocator frees its memory blocks through the device: it goes first (the
            // module and its Context, which shared it, are gone by now).
            drop(allocator);
            self.device.destroy_device(None);
        }
    }
}

/// What sets a graphics pipeline apart; the rest is common to the examples' passes: one
/// colour attachment and a D32 depth attachment (dynamic rendering), dynamic viewport and
/// scissor, no culling (closed boxes, two-sided quads), the reversed-Z depth test (cleared
/// to 0, nearer is larger).
pub struct PipelineDesc<'a> {
    pub vert: &'a [u8],
    pub frag: &'a [u8],
    /// Vertices from a buffer (VERTEX_STRIDE: position, normal) as a triangle list; else
    /// none (the vertex shader makes them) as triangle strips.
    pub vertex_buffer: bool,
    pub depth_write: bool,
    pub blend: vk::PipelineColorBlendAttachmentState,
    pub color_format: vk::Format,
}

impl Host {
    /// The instance (validated with `validate`), the best device (`pick_device`), made by
    /// `create_device` and checked for the module's features, its allocator and the G-buffer
    /// pipeline.
    pub fn new(app_name: &CStr, validate: bool, create_device: CreateDevice) -> Result<Self> {
        let instance = HostInstance::new(app_name, validate)?;
        let (physical_device, queue_family) = pick_device(&instance.instance)?;
        let (device, enabled) = create_device(&instance.instance, physical_device, queue_family)?;
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        let mut host = Self {
            physical_device,
            queue_family,
            queue,
            device,
            enabled,
            debug_utils: validate,
            allocator: None,
            owned: Vec::new(),
            gbuffer: Default::default(),
            instance,
        };
        let missing = host.enabled.missing();
        if !missing.is_empty() {
            return Err(Error::Unsupported(format!(
                "the device lacks {} (of {})",
                missing.join(", "),
                REQUIRED_FEATURES.join(", ")
            )));
        }
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: host.instance.instance.clone(),
            device: host.device.clone(),
            physical_device,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        })
        .map_err(|e| Error::Memory(e.to_string()))?;
        host.allocator = Some(Arc::new(Mutex::new(allocator)));
        // Two matrices of push constants: clip from object, normals from object.
        let layout = host.pipeline_layout(&[], 128)?;
        let gbuffer = PipelineDesc {
            vert: GBUFFER_VERT,
            frag: GBUFFER_FRAG,
            vertex_buffer: true,
            depth_write: true,
            blend: vk::PipelineColorBlendAttachmentState::default()
                .color_write_mask(vk::ColorComponentFlags::RGBA),
            color_format: NORMAL_FORMAT,
        };
        host.gbuffer = (layout, host.pipeline(layout, &gbuffer)?);
        Ok(host)
    }

    pub fn instance(&self) -> &ash::Instance {
        &self.instance.instance
    }

    pub fn device_name(&self) -> String {
        let props = unsafe {
            self.instance()
                .get_physical_device_properties(self.physical_device)
        };
        props
            .device_name_as_c_str()
            .map_or("?".into(), |n| n.to_string_lossy().into_owned())
    }

    /// The module's context on the host's device and allocator.
    ///
    /// # Safety
    /// The host outlives the context and everything made from it.
    pub unsafe fn context(&self) -> Result<Arc<Context>> {
        // SAFETY: the instance, physical device, device and allocator belong together and are
        // described as created (API_VERSION, what `create_device` enabled, debug utils
        // exactly with validation); the caller keeps them alive.
        unsafe {
            Context::from_host(HostDevice {
                entry: self.instance.entry.clone(),
                instance: self.instance.instance.clone(),
                instance_api_version: API_VERSION,
                physical_device: self.physical_device,
                device: self.device.clone(),
                enabled: self.enabled,
                queue_family: self.queue_family,
                allocator: self.allocator().clone(),
                debug_utils: self.debug_utils,
            })
        }
    }

    fn allocator(&self) -> &Arc<Mutex<Allocator>> {
        self.allocator.as_ref().expect("set by Host::new")
    }

    /// Destroyed with the host's other objects, newest first.
    // Only forward_query has objects of its own kind (a descriptor-set layout).
    #[allow(dead_code)]
    pub fn own(&mut self, object: Owned) {
        self.owned.push(object);
    }

    fn allocate(
        &self,
        name: &str,
        requirements: vk::MemoryRequirements,
        location: MemoryLocation,
        linear: bool,
    ) -> Result<Allocation> {
        self.allocator()
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location,
                linear,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| Error::Memory(e.to_string()))
    }

    pub fn buffer(
        &mut self,
        name: &str,
        size: vk::DeviceSize,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Result<vk::Buffer> {
        let info = vk::BufferCreateInfo::default().size(size).usage(usage);
        let buffer = unsafe { self.device.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let requirements = unsafe { self.device.get_buffer_memory_requirements(buffer) };
        let allocation = match self.allocate(name, requirements, location, true) {
            Ok(a) => a,
            Err(e) => {
                unsafe { self.device.destroy_buffer(buffer, None) };
                return Err(e);
            }
        };
        let (memory, offset) = unsafe { (allocation.memory(), allocation.offset()) };
        self.owned.push(Owned::Buffer(buffer, allocation));
        unsafe { self.device.bind_buffer_memory(buffer, memory, offset) }
            .vk("vkBindBufferMemory")?;
        Ok(buffer)
    }

    /// The mapped bytes of a host-visible buffer made by [`Self::buffer`].
    pub fn mapped(&mut self, buffer: vk::Buffer) -> Result<&mut [u8]> {
        self.owned
            .iter_mut()
            .find_map(|o| match o {
                Owned::Buffer(b, a) if *b == buffer => a.mapped_slice_mut(),
                _ => None,
            })
            .ok_or_else(|| Error::Memory("the buffer is not mapped".into()))
    }

    /// A 2D image of the frame's size with one view of `aspect`.
    pub fn image(
        &mut self,
        name: &str,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
    ) -> Result<(vk::Image, vk::ImageView)> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(extent().into())
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        let image = unsafe { self.device.create_image(&info, None) }.vk("vkCreateImage")?;
        let requirements = unsafe { self.device.get_image_memory_requirements(image) };
        let allocation = match self.allocate(name, requirements, MemoryLocation::GpuOnly, false) {
            Ok(a) => a,
            Err(e) => {
                unsafe { self.device.destroy_image(image, None) };
                return Err(e);
            }
        };
        let (memory, offset) = unsafe { (allocation.memory(), allocation.offset()) };
        self.owned.push(Owned::Image(image, allocation));
        unsafe { self.device.bind_image_memory(image, memory, offset) }.vk("vkBindImageMemory")?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(image)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(format)
            .subresource_range(range(aspect));
        let view =
            unsafe { self.device.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
        self.owned.push(Owned::View(view));
        Ok((image, view))
    }

    /// A pipeline layout: `sets` in order, and `push` bytes of vertex-shader push constants.
    pub fn pipeline_layout(
        &mut self,
        sets: &[vk::DescriptorSetLayout],
        push: u32,
    ) -> Result<vk::PipelineLayout> {
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::VERTEX)
            .size(push)];
        let info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(sets)
            .push_constant_ranges(&push);
        let layout = unsafe { self.device.create_pipeline_layout(&info, None) }
            .vk("vkCreatePipelineLayout")?;
        self.owned.push(Owned::PipelineLayout(layout));
        Ok(layout)
    }

    pub fn pipeline(
        &mut self,
        layout: vk::PipelineLayout,
        desc: &PipelineDesc,
    ) -> Result<vk::Pipeline> {
        let vert = self.shader(desc.vert)?;
        let frag = match self.shader(desc.frag) {
            Ok(f) => f,
            Err(e) => {
                unsafe { self.device.destroy_shader_module(vert, None) };
                return Err(e);
            }
        };
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vert)
                .name(c"main"),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(frag)
                .name(c"main"),
        ];
        let bindings = [vk::VertexInputBindingDescription::default()
            .binding(0)
            .stride(VERTEX_STRIDE)
            .input_rate(vk::VertexInputRate::VERTEX)];
        let attributes = [
            vk::VertexInputAttributeDescription::default()
                .location(0)
                .format(vk::Format::R32G32B32_SFLOAT)
                .offset(0),
            vk::VertexInputAttributeDescription::default()
                .location(1)
                .format(vk::Format::R32G32B32_SFLOAT)
                .offset(12),
        ];
        let mut vertex_input = vk::PipelineVertexInputStateCreateInfo::default();
        let mut assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_STRIP);
        if desc.vertex_buffer {
            vertex_input = vertex_input
                .vertex_binding_descriptions(&bindings)
                .vertex_attribute_descriptions(&attributes);
            assembly = assembly.topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        }
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(desc.depth_write)
            .depth_compare_op(vk::CompareOp::GREATER);
        let blend = [desc.blend];
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend);
        let dynamic = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic);
        let color_formats = [desc.color_format];
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(&color_formats)
            .depth_attachment_format(DEPTH_FORMAT);
        let info = vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout)
            .push_next(&mut rendering);
        let created = unsafe {
            self.device
                .create_graphics_pipelines(vk::PipelineCache::null(), &[info], None)
        };
        unsafe {
            self.device.destroy_shader_module(vert, None);
            self.device.destroy_shader_module(frag, None);
        }
        let pipeline = created
            .map_err(|(_, result)| Error::Vulkan {
                call: "vkCreateGraphicsPipelines",
                result,
            })?
            .remove(0);
        self.owned.push(Owned::Pipeline(pipeline));
        Ok(pipeline)
    }

    fn shader(&self, spv: &[u8]) -> Result<vk::ShaderModule> {
        // include_bytes! gives no 4-byte alignment: read_spv copies into u32 words.
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spv)).map_err(|e| Error::Io {
            path: "example SPIR-V".into(),
            message: e.to_string(),
        })?;
        let info = vk::ShaderModuleCreateInfo::default().code(&words);
        unsafe { self.device.create_shader_module(&info, None) }.vk("vkCreateShaderModule")
    }

    /// A frame slot: its command pool and buffer, fence and G-buffer images.
    pub fn slot(&mut self, s: usize) -> Result<Slot> {
        let (depth, depth_view) = self.image(
            &format!("depth {s}"),
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
            vk::ImageAspectFlags::DEPTH,
        )?;
        let (normal, normal_view) = self.image(
            &format!("normal {s}"),
            NORMAL_FORMAT,
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
            vk::ImageAspectFlags::COLOR,
        )?;
        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(self.queue_family);
        let pool = unsafe { self.device.create_command_pool(&pool_info, None) }
            .vk("vkCreateCommandPool")?;
        self.owned.push(Owned::CommandPool(pool));
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        let cmd = unsafe { self.device.allocate_command_buffers(&alloc) }
            .vk("vkAllocateCommandBuffers")?[0];
        let fence = unsafe {
            self.device
                .create_fence(&vk::FenceCreateInfo::default(), None)
        }
        .vk("vkCreateFence")?;
        self.owned.push(Owned::Fence(fence));
        Ok(Slot {
            pool,
            cmd,
            fence,
            depth,
            depth_view,
            normal,
            normal_view,
            in_flight: false,
        })
    }

    /// Waits for the slot's last submission, if any (then true: that frame completed).
    pub fn wait(&self, slot: &mut Slot) -> Result<bool> {
        if !slot.in_flight {
            return Ok(false);
        }
        let d = &self.device;
        unsafe { d.wait_for_fences(&[slot.fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        unsafe { d.reset_fences(&[slot.fence]) }.vk("vkResetFences")?;
        slot.in_flight = false;
        Ok(true)
    }

    /// Begins the slot's command buffer (its last submission waited for).
    pub fn begin(&self, slot: &Slot) -> Result<vk::CommandBuffer> {
        let d = &self.device;
        unsafe {
            d.reset_command_pool(slot.pool, vk::CommandPoolResetFlags::empty())
                .vk("vkResetCommandPool")?;
            let begin = vk::CommandBufferBeginInfo::default()
                .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            d.begin_command_buffer(slot.cmd, &begin)
                .vk("vkBeginCommandBuffer")?;
        }
        Ok(slot.cmd)
    }

    /// Ends the slot's command buffer and submits it with the slot's fence.
    pub fn submit(&self, slot: &mut Slot) -> Result<()> {
        let d = &self.device;
        unsafe {
            d.end_command_buffer(slot.cmd).vk("vkEndCommandBuffer")?;
            let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(slot.cmd)];
            let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
            d.queue_submit2(self.queue, &submit, slot.fence)
                .vk("vkQueueSubmit2")?;
        }
        slot.in_flight = true;
        Ok(())
    }

    /// The host's G-buffer pass: depth and world normals of every object, cleared first.
    /// `depth_read` is where the slot's last frame's reads of the depth ended.
    pub fn record_gbuffer(
        &self,
        cmd: vk::CommandBuffer,
        slot: &Slot,
        objects: &[SceneObject],
        camera: &Camera,
        depth_read: State,
    ) {
        let d = &self.device;
        pipeline_barrier(
            d,
            cmd,
            &[
                // The slot's last frame's reads (of the depth, `depth_read`; of the normals, the
                // module's) before the G-buffer overwrites the images (old contents discarded).
                transition(
                    slot.depth,
                    vk::ImageAspectFlags::DEPTH,
                    depth_read,
                    DEPTH_ATTACHMENT,
                ),
                transition(
                    slot.normal,
                    vk::ImageAspectFlags::COLOR,
                    READ_BY_MODULE,
                    COLOR_ATTACHMENT,
                ),
            ],
            &[],
        );
        let color = [cleared_color(slot.normal_view)];
        // Reversed Z: 0 is "no geometry".
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(slot.depth_view)
            .image_layout(DEPTH_ATTACHMENT.layout)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let (layout, pipeline) = self.gbuffer;
        let clip_from_world = camera.clip_from_world();
        unsafe {
            begin_rendering(d, cmd, pipeline, &color, &depth);
            for o in objects {
                // The pipeline's stride is VERTEX_STRIDE, as the meshes say.
                d.cmd_bind_vertex_buffers(cmd, 0, &[o.mesh.vertex_buffer], &[o.mesh.vertex_offset]);
                // Composed in f64, as the module does, then rounded once.
                let clip_from_object = (clip_from_world * o.world_from_object).as_mat4();
                let normal_from_object = o.world_from_object.inverse().transpose().as_mat4();
                let push: Vec<u8> = clip_from_object
                    .to_cols_array()
                    .iter()
                    .chain(&normal_from_object.to_cols_array())
                    .flat_map(|f| f.to_ne_bytes())
                    .collect();
                d.cmd_push_constants(cmd, layout, vk::ShaderStageFlags::VERTEX, 0, &push);
                d.cmd_draw(cmd, o.mesh.count, 1, o.mesh.first, 0);
            }
            d.cmd_end_rendering(cmd);
        }
    }

    /// The slot's G-buffer as the module's inputs, in `depth_layout` and `normal_layout` (of
    /// `DEPTH_INPUT_LAYOUTS` and `NORMAL_INPUT_LAYOUTS`), after the barrier that takes them
    /// there.
    pub fn module_inputs(
        &self,
        cmd: vk::CommandBuffer,
        slot: &Slot,
        camera: &Camera,
        depth_layout: vk::ImageLayout,
        normal_layout: vk::ImageLayout,
    ) -> AoInputs {
        pipeline_barrier(
            &self.device,
            cmd,
            &[
                // The G-buffer's depth writes before the module's fragment-shader samples,
                // in the layout the inputs name.
                transition(
                    slot.depth,
                    vk::ImageAspectFlags::DEPTH,
                    DEPTH_ATTACHMENT,
                    sampled_by_module(depth_layout),
                ),
                // Likewise the normals.
                transition(
                    slot.normal,
                    vk::ImageAspectFlags::COLOR,
                    COLOR_ATTACHMENT,
                    sampled_by_module(normal_layout),
                ),
            ],
            &[],
        );
        AoInputs {
            depth: slot.depth_view,
            depth_layout,
            normal: slot.normal_view,
            normal_layout,
            normal_encoding: NormalEncoding::Xyz,
            normal_space: NormalSpace::World,
            view: camera.view,
            projection: camera.projection,
            reversed_z: true,
        }
    }

    /// Copies `image` (of the frame's size, colour, in COPY_SOURCE) into `buffer`, visible to
    /// the host once the fence signals.
    pub fn record_readback(&self, cmd: vk::CommandBuffer, image: vk::Image, buffer: vk::Buffer) {
        let d = &self.device;
        let region = vk::BufferImageCopy::default()
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            })
            .image_extent(extent().into());
        unsafe { d.cmd_copy_image_to_buffer(cmd, image, COPY_SOURCE.layout, buffer, &[region]) };
        // The copy's writes made available to host reads after the wait.
        let copied = (
            vk::PipelineStageFlags2::COPY,
            vk::AccessFlags2::TRANSFER_WRITE,
        );
        pipeline_barrier(d, cmd, &[], &[buffer_barrier(buffer, copied, HOST_READ)]);
    }
}

/// Begins dynamic rendering of the frame's area into one colour and one depth attachment and
/// binds a graphics pipeline with its viewport and scissor.
///
/// # Safety
/// `cmd` is recording, outside a render pass; the attachments are in the layouts they name.
pub unsafe fn begin_rendering(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    pipeline: vk::Pipeline,
    color: &[vk::RenderingAttachmentInfo],
    depth: &vk::RenderingAttachmentInfo,
) {
    let area: vk::Rect2D = extent().into();
    let rendering = vk::RenderingInfo::default()
        .render_area(area)
        .layer_count(1)
        .color_attachments(color)
        .depth_attachment(depth);
    let viewport = vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: WIDTH as f32,
        height: HEIGHT as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    };
    unsafe {
        d.cmd_begin_rendering(cmd, &rendering);
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline);
        d.cmd_set_viewport(cmd, 0, &[viewport]);
        d.cmd_set_scissor(cmd, 0, &[area]);
    }
}

/// A colour attachment in COLOR_ATTACHMENT, cleared to 0 and stored.
pub fn cleared_color(view: vk::ImageView) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(view)
        .image_layout(COLOR_ATTACHMENT.layout)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(vk::ClearValue {
            color: vk::ClearColorValue { float32: [0.0; 4] },
        })
}

fn extent() -> vk::Extent2D {
    vk::Extent2D {
        width: WIDTH,
        height: HEIGHT,
    }
}

/// A discrete GPU, else an integrated one, else anything (lavapipe): Vulkan 1.3 with a queue
/// that does graphics, compute and timestamps.
fn pick_device(instance: &ash::Instance) -> Result<(vk::PhysicalDevice, u32)> {
    let devices =
        unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    let mut best: Option<(u32, vk::PhysicalDevice, u32)> = None;
    for pd in devices {
        let props = unsafe { instance.get_physical_device_properties(pd) };
        if props.api_version < vk::API_VERSION_1_3 {
            continue;
        }
        let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
        let Some(family) = families.iter().position(|f| {
            f.queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
                && f.timestamp_valid_bits > 0
        }) else {
            continue;
        };
        let rank = match props.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => 0,
            vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
            _ => 2,
        };
        if best.is_none_or(|(r, _, _)| rank < r) {
            best = Some((rank, pd, family as u32));
        }
    }
    best.map(|(_, pd, f)| (pd, f))
        .ok_or_else(|| Error::Unsupported("no Vulkan 1.3 device with a graphics queue".into()))
}

fn range(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange {
        aspect_mask: aspect,
        base_mip_level: 0,
        level_count: 1,
        base_array_layer: 0,
        layer_count: 1,
    }
}

/// Where an image is between two commands: the stages and accesses that touch it and its layout.
#[derive(Clone, Copy)]
pub struct State {
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
    pub layout: vk::ImageLayout,
}

/// Where depth attachments are loaded, tested and written.
pub const FRAGMENT_TESTS: vk::PipelineStageFlags2 = vk::PipelineStageFlags2::from_raw(
    vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS.as_raw()
        | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS.as_raw(),
);

/// Depth-tested and written by the G-buffer pass.
pub const DEPTH_ATTACHMENT: State = State {
    stage: FRAGMENT_TESTS,
    access: vk::AccessFlags2::from_raw(
        vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ.as_raw()
            | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw(),
    ),
    layout: vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
};

/// Written as a colour attachment: the G-buffer's normals, the AO image as the module hands
/// it back after `record_frame` (COLOR_ATTACHMENT_OUTPUT, COLOR_ATTACHMENT_WRITE), a forward
/// pass's target.
pub const COLOR_ATTACHMENT: State = State {
    stage: vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
    access: vk::AccessFlags2::COLOR_ATTACHMENT_WRITE,
    layout: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
};

/// What `AoInputs` asks of the depth and normal images: the G-buffer's writes visible to
/// fragment-shader sampled reads, in the layout the inputs name.
fn sampled_by_module(layout: vk::ImageLayout) -> State {
    State {
        stage: vk::PipelineStageFlags2::FRAGMENT_SHADER,
        access: vk::AccessFlags2::SHADER_SAMPLED_READ,
        layout,
    }
}

/// The G-buffer images once the module's last frame in the slot read them: its reads end in
/// the fragment stage (the module orders its compute reads before it), nothing to make
/// available, contents no longer needed.
pub const READ_BY_MODULE: State = State {
    stage: vk::PipelineStageFlags2::FRAGMENT_SHADER,
    access: vk::AccessFlags2::NONE,
    layout: vk::ImageLayout::UNDEFINED,
};

/// Source of a readback copy.
pub const COPY_SOURCE: State = State {
    stage: vk::PipelineStageFlags2::COPY,
    access: vk::AccessFlags2::TRANSFER_READ,
    layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
};

/// A buffer's stages and accesses.
pub type Access = (vk::PipelineStageFlags2, vk::AccessFlags2);

/// Read by the host after the fence.
pub const HOST_READ: Access = (vk::PipelineStageFlags2::HOST, vk::AccessFlags2::HOST_READ);

pub fn transition(
    image: vk::Image,
    aspect: vk::ImageAspectFlags,
    from: State,
    to: State,
) -> vk::ImageMemoryBarrier2<'static> {
    vk::ImageMemoryBarrier2::default()
        .src_stage_mask(from.stage)
        .src_access_mask(from.access)
        .dst_stage_mask(to.stage)
        .dst_access_mask(to.access)
        .old_layout(from.layout)
        .new_layout(to.layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range(aspect))
}

pub fn buffer_barrier(
    buffer: vk::Buffer,
    (src_stage, src_access): Access,
    (dst_stage, dst_access): Access,
) -> vk::BufferMemoryBarrier2<'static> {
    vk::BufferMemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .buffer(buffer)
        .offset(0)
        .size(vk::WHOLE_SIZE)
}

pub fn pipeline_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    images: &[vk::ImageMemoryBarrier2],
    buffers: &[vk::BufferMemoryBarrier2],
) {
    let dependency = vk::DependencyInfo::default()
        .image_memory_barriers(images)
        .buffer_memory_barriers(buffers);
    unsafe { device.cmd_pipeline_barrier2(cmd, &dependency) };
}

/// One frame slot: the host's command buffer, fence and G-buffer.
pub struct Slot {
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    pub depth: vk::Image,
    pub depth_view: vk::ImageView,
    pub normal: vk::Image,
    pub normal_view: vk::ImageView,
    /// Submitted and not yet waited for.
    pub in_flight: bool,
}

/// Bytes from one vertex to the next: position, then normal (R32G32B32_SFLOAT each).
const VERTEX_STRIDE: u32 = 24;
/// Vertices of one box: 6 faces of 2 triangles.
const BOX_VERTICES: u32 = 36;

/// A box's 36 vertices, [position, normal] each, as a triangle list.
fn box_vertices(b: &Aabb) -> Vec<[f32; 6]> {
    let (lo, hi) = (b.min.as_vec3(), b.max.as_vec3());
    let mut out = Vec::new();
    for axis in 0..3 {
        for side in [lo[axis], hi[axis]] {
            let mut normal = [0.0f32; 3];
            normal[axis] = if side == hi[axis] { 1.0 } else { -1.0 };
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut p = [0.0f32; 3];
                p[axis] = side;
                p[u] = a;
                p[v] = b;
                [p[0], p[1], p[2], normal[0], normal[1], normal[2]]
            };
            let quad = [
                corner(lo[u], lo[v]),
                corner(hi[u], lo[v]),
                corner(hi[u], hi[v]),
                corner(lo[u], hi[v]),
            ];
            out.extend([quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]);
        }
    }
    out
}

/// One object of the host's scene, drawn by the host and voxelized by the module.
pub struct SceneObject {
    mesh: MeshRef,
    world_from_object: DMat4,
    id: ObjectId,
}

/// The module over the scene: its bounds, R = 0.5 (a voxel of 0.125) and the defaults:
/// R8_UNORM AO, the brick layout the queries read, 2 slots, the cosine estimator.
pub fn module_desc() -> ModuleDesc {
    let bounds = Aabb {
        min: DVec3::new(-3.0, -0.25, -3.0),
        max: DVec3::new(3.0, 1.6, 3.0),
    };
    ModuleDesc::new(bounds, 0.5, WIDTH, HEIGHT)
}

/// The scene's meshes in one host-visible vertex buffer (`name`), drawn by the host and read
/// in place by the module: the slab at vertex 0, the unit cube the boxes share after it. Its
/// objects, added to the module; the mover last.
///
/// # Safety
/// `host` outlives `module` (which reads the vertex buffer).
pub unsafe fn add_scene(
    host: &mut Host,
    module: &mut AoModule,
    name: &str,
) -> Result<Vec<SceneObject>> {
    let slab = Aabb {
        min: DVec3::new(-3.0, -0.25, -3.0),
        max: DVec3::new(3.0, 0.0, 3.0),
    };
    let unit = Aabb {
        min: DVec3::splat(-0.5),
        max: DVec3::splat(0.5),
    };
    let vertices: Vec<[f32; 6]> = [box_vertices(&slab), box_vertices(&unit)].concat();
    let bytes: Vec<u8> = vertices
        .iter()
        .flatten()
        .flat_map(|f| f.to_ne_bytes())
        .collect();
    let vertex_buffer = host.buffer(
        name,
        bytes.len() as u64,
        vk::BufferUsageFlags::VERTEX_BUFFER,
        MemoryLocation::CpuToGpu,
    )?;
    // Written before the first submission, which makes host writes visible to the device.
    host.mapped(vertex_buffer)?[..bytes.len()].copy_from_slice(&bytes);
    let mesh = |first: u32| MeshRef {
        vertex_buffer,
        vertex_offset: 0,
        vertex_stride: VERTEX_STRIDE,
        position_format: vk::Format::R32G32B32_SFLOAT,
        indices: None,
        first,
        count: BOX_VERTICES,
        base_vertex: 0,
    };
    let cube_at =
        |centre: DVec3, size: DVec3| DMat4::from_translation(centre) * DMat4::from_scale(size);
    let scene = [
        ("slab", mesh(0), slab, DMat4::IDENTITY, Motion::Static),
        (
            "tall box",
            mesh(BOX_VERTICES),
            unit,
            cube_at(DVec3::new(-1.0, 0.75, -0.6), DVec3::new(0.8, 1.5, 0.8)),
            Motion::Static,
        ),
        (
            "wide box",
            mesh(BOX_VERTICES),
            unit,
            cube_at(DVec3::new(1.1, 0.35, -0.9), DVec3::new(1.4, 0.7, 0.9)),
            Motion::Static,
        ),
        (
            "mover",
            mesh(BOX_VERTICES),
            unit,
            mover_at(0),
            Motion::Dynamic,
        ),
    ];
    let mut objects = Vec::new();
    for (name, mesh, object_bounds, world_from_object, motion) in scene {
        let desc = ObjectDesc::solid(name, mesh, object_bounds, world_from_object, motion);
        // SAFETY: the vertex buffer is the device's, VERTEX_BUFFER, holds both meshes, and is
        // destroyed by `host` after the module (the caller's promise).
        let id = unsafe { module.add_object(desc)? };
        objects.push(SceneObject {
            mesh,
            world_from_object,
            id,
        });
    }
    Ok(objects)
}

/// The mover's object-to-world transform at a frame: a 0.7 cube going round on the slab.
fn mover_at(frame: u32) -> DMat4 {
    let a = std::f64::consts::TAU * frame as f64 / FRAMES as f64;
    let centre = DVec3::new(0.3 + 0.8 * a.cos(), 0.35, 1.1 + 0.8 * a.sin());
    DMat4::from_translation(centre) * DMat4::from_scale(DVec3::splat(0.7))
}

/// Moves the mover (the last object) to where it is at `frame`, for the host and the module.
pub fn move_mover(module: &mut AoModule, objects: &mut [SceneObject], frame: u32) -> Result<()> {
    let mover = objects.last_mut().expect("the mover is the last object");
    mover.world_from_object = mover_at(frame);
    module.set_transform(mover.id, mover.world_from_object)
}

/// The examples' camera: above and in front of the slab, looking at its centre, 50° high.
pub struct Camera {
    pub view: DMat4,
    pub projection: DMat4,
}

impl Camera {
    pub fn new() -> Self {
        let eye = DVec3::new(3.5, 4.0, 5.0);
        Self {
            view: look_at(eye, DVec3::new(0.0, 0.2, 0.0), DVec3::Y),
            projection: projection(50f64.to_radians(), WIDTH as f64 / HEIGHT as f64, 0.1),
        }
    }

    pub fn clip_from_world(&self) -> DMat4 {
        self.projection * self.view
    }
}

/// World to view, right-handed (the camera looks down -z, y up).
fn look_at(eye: DVec3, target: DVec3, up: DVec3) -> DMat4 {
    let f = (target - eye).normalize();
    let s = f.cross(up).normalize();
    let u = s.cross(f);
    DMat4::from_cols(
        DVec4::new(s.x, u.x, -f.x, 0.0),
        DVec4::new(s.y, u.y, -f.y, 0.0),
        DVec4::new(s.z, u.z, -f.z, 0.0),
        DVec4::new(-s.dot(eye), -u.dot(eye), f.dot(eye), 1.0),
    )
}

/// Reversed-Z perspective with an infinite far plane (depth = near / distance), y down as
/// Vulkan's framebuffer.
fn projection(fovy: f64, aspect: f64, near: f64) -> DMat4 {
    let f = 1.0 / (fovy * 0.5).tan();
    DMat4::from_cols(
        DVec4::new(f / aspect, 0.0, 0.0, 0.0),
        DVec4::new(0.0, -f, 0.0, 0.0),
        DVec4::new(0.0, 0.0, 0.0, -1.0),
        DVec4::new(0.0, 0.0, near, 0.0),
    )
}
