//! A host engine that embeds slicemap-ao's core alone (no `tooling` feature), naming only the
//! crate root: its own instance (with `--validate`, the Khronos validation layer with
//! synchronization validation, and a messenger that counts its messages), device, gpu-allocator,
//! vertex buffer and G-buffer pipeline (dynamic rendering, reversed-Z D32 depth, RGBA16F world
//! normals), two frames in flight, and every state docs/embedding.md names for the depth and
//! normal inputs and the slot's AO image, each reached by a barrier of its own. Sixty frames of
//! a slab with three boxes, one of them moving. Exits non-zero on any validation message, or
//! when the boxes occlude nothing (or everything).
//!
//! `cargo run --release --no-default-features --example core_host -- --validate`

use glam::{DMat4, DVec3, DVec4};
use slicemap_ao::ash::{self, vk};
use slicemap_ao::gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use slicemap_ao::gpu_allocator::MemoryLocation;
use slicemap_ao::{
    create_device, Aabb, AoInputs, AoModule, Context, EnabledFeatures, Error, HostDevice, MeshRef,
    ModuleDesc, Motion, NormalEncoding, NormalSpace, ObjectDesc, ObjectId, Pass, PassTimings,
    Result, DEPTH_INPUT_LAYOUTS, NORMAL_INPUT_LAYOUTS, REQUIRED_FEATURES,
};
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

const WIDTH: u32 = 256;
const HEIGHT: u32 = 256;
const FRAMES: u32 = 60;
const SLOTS: usize = 2;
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

/// Names the failed Vulkan call in the crate's error type.
trait VkCall<T> {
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
    fn new(validate: bool) -> Result<Self> {
        // SAFETY: the system loader, loaded once and never unloaded while in use.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let app = vk::ApplicationInfo::default()
            .application_name(c"core_host")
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

/// A Vulkan object the host made through its device; `Host` destroys them newest first.
enum Owned {
    Buffer(vk::Buffer, Allocation),
    Image(vk::Image, Allocation),
    View(vk::ImageView),
    PipelineLayout(vk::PipelineLayout),
    Pipeline(vk::Pipeline),
    CommandPool(vk::CommandPool),
    Fence(vk::Fence),
}

/// The host engine's device, queue, allocator and objects.
struct Host {
    physical_device: vk::PhysicalDevice,
    queue_family: u32,
    queue: vk::Queue,
    device: ash::Device,
    /// What `create_device` enabled, for `HostDevice::enabled`.
    enabled: EnabledFeatures,
    allocator: Option<Arc<Mutex<Allocator>>>,
    owned: Vec<Owned>,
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

impl Host {
    fn new(validate: bool) -> Result<Self> {
        let instance = HostInstance::new(validate)?;
        let (physical_device, queue_family) = pick_device(&instance.instance)?;
        // Exactly the module's features and extension, and what it enabled; an engine with
        // features of its own enables REQUIRED_FEATURES in its own vkCreateDevice instead.
        let (device, enabled) = create_device(&instance.instance, physical_device, queue_family)?;
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        let mut host = Self {
            physical_device,
            queue_family,
            queue,
            device,
            enabled,
            allocator: None,
            owned: Vec::new(),
            instance,
        };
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
        Ok(host)
    }

    fn allocator(&self) -> &Arc<Mutex<Allocator>> {
        self.allocator.as_ref().expect("set by Host::new")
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

    fn buffer(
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
    fn mapped(&mut self, buffer: vk::Buffer) -> Result<&mut [u8]> {
        self.owned
            .iter_mut()
            .find_map(|o| match o {
                Owned::Buffer(b, a) if *b == buffer => a.mapped_slice_mut(),
                _ => None,
            })
            .ok_or_else(|| Error::Memory("the buffer is not mapped".into()))
    }

    /// A 2D image of the frame's size with one view of `aspect`.
    fn image(
        &mut self,
        name: &str,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
    ) -> Result<(vk::Image, vk::ImageView)> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(vk::Extent3D {
                width: WIDTH,
                height: HEIGHT,
                depth: 1,
            })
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

    /// The G-buffer pipeline: 24-byte vertices (position, normal), two push-constant matrices,
    /// reversed-Z depth test.
    fn gbuffer_pipeline(&mut self) -> Result<(vk::PipelineLayout, vk::Pipeline)> {
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::VERTEX)
            .size(128)];
        let layout_info = vk::PipelineLayoutCreateInfo::default().push_constant_ranges(&push);
        let layout = unsafe { self.device.create_pipeline_layout(&layout_info, None) }
            .vk("vkCreatePipelineLayout")?;
        self.owned.push(Owned::PipelineLayout(layout));

        let vert = self.shader(GBUFFER_VERT)?;
        let frag = match self.shader(GBUFFER_FRAG) {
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
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&bindings)
            .vertex_attribute_descriptions(&attributes);
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        // Closed boxes, no culling: the depth test keeps the nearest faces.
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        // Reversed Z: cleared to 0, nearer is larger.
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(true)
            .depth_compare_op(vk::CompareOp::GREATER);
        let blend = [vk::PipelineColorBlendAttachmentState::default()
            .color_write_mask(vk::ColorComponentFlags::RGBA)];
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend);
        let dynamic = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic);
        let color_formats = [NORMAL_FORMAT];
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
        Ok((layout, pipeline))
    }

    fn shader(&self, spv: &[u8]) -> Result<vk::ShaderModule> {
        // include_bytes! gives no 4-byte alignment: read_spv copies into u32 words.
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spv)).map_err(|e| Error::Io {
            path: "core_gbuffer SPIR-V".into(),
            message: e.to_string(),
        })?;
        let info = vk::ShaderModuleCreateInfo::default().code(&words);
        unsafe { self.device.create_shader_module(&info, None) }.vk("vkCreateShaderModule")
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
struct State {
    stage: vk::PipelineStageFlags2,
    access: vk::AccessFlags2,
    layout: vk::ImageLayout,
}

/// Depth-tested and written by the G-buffer pass.
const DEPTH_ATTACHMENT: State = State {
    stage: vk::PipelineStageFlags2::from_raw(
        vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS.as_raw()
            | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS.as_raw(),
    ),
    access: vk::AccessFlags2::from_raw(
        vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ.as_raw()
            | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw(),
    ),
    layout: vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
};

/// Written as a colour attachment: the G-buffer's normals, and the AO image as the module
/// hands it back after `record_frame` (COLOR_ATTACHMENT_OUTPUT, COLOR_ATTACHMENT_WRITE).
const COLOR_ATTACHMENT: State = State {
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
const READ_BY_MODULE: State = State {
    stage: vk::PipelineStageFlags2::FRAGMENT_SHADER,
    access: vk::AccessFlags2::NONE,
    layout: vk::ImageLayout::UNDEFINED,
};

/// Source of the AO readback copy.
const COPY_SOURCE: State = State {
    stage: vk::PipelineStageFlags2::COPY,
    access: vk::AccessFlags2::TRANSFER_READ,
    layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
};

fn transition(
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

fn pipeline_barrier(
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
struct SceneObject {
    mesh: MeshRef,
    world_from_object: DMat4,
    id: ObjectId,
}

/// One frame slot: the host's command buffer, fence and G-buffer.
struct Slot {
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    depth: vk::Image,
    depth_view: vk::ImageView,
    normal: vk::Image,
    normal_view: vk::ImageView,
    /// Submitted and not yet waited for.
    in_flight: bool,
}

/// What the run measured.
struct Summary {
    device: String,
    timings: Vec<PassTimings>,
    mean_ao: f64,
    darker_than_0_9: usize,
    black: usize,
    pixels: usize,
}

/// The mover's object-to-world transform at a frame: a 0.7 cube going round on the slab.
fn mover_at(frame: u32) -> DMat4 {
    let a = std::f64::consts::TAU * frame as f64 / FRAMES as f64;
    let centre = DVec3::new(0.3 + 0.8 * a.cos(), 0.35, 1.1 + 0.8 * a.sin());
    DMat4::from_translation(centre) * DMat4::from_scale(DVec3::splat(0.7))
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

fn run(validate: bool) -> Result<Summary> {
    let mut host = Host::new(validate)?;
    let props = unsafe {
        host.instance
            .instance
            .get_physical_device_properties(host.physical_device)
    };
    let device_name = props
        .device_name_as_c_str()
        .map_or("?".into(), |n| n.to_string_lossy().into_owned());
    let missing = host.enabled.missing();
    if !missing.is_empty() {
        return Err(Error::Unsupported(format!(
            "the device lacks {} (of {})",
            missing.join(", "),
            REQUIRED_FEATURES.join(", ")
        )));
    }

    // The scene's meshes in one host-visible vertex buffer, drawn by the host and read in
    // place by the module: the slab at vertex 0, the unit cube the boxes share after it.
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
        "core_host vertices",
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

    let (layout, pipeline) = host.gbuffer_pipeline()?;
    let mut slots = Vec::new();
    for s in 0..SLOTS {
        let (depth, depth_view) = host.image(
            &format!("depth {s}"),
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
            vk::ImageAspectFlags::DEPTH,
        )?;
        let (normal, normal_view) = host.image(
            &format!("normal {s}"),
            NORMAL_FORMAT,
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED,
            vk::ImageAspectFlags::COLOR,
        )?;
        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(host.queue_family);
        let pool = unsafe { host.device.create_command_pool(&pool_info, None) }
            .vk("vkCreateCommandPool")?;
        host.owned.push(Owned::CommandPool(pool));
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        let cmd = unsafe { host.device.allocate_command_buffers(&alloc) }
            .vk("vkAllocateCommandBuffers")?[0];
        let fence = unsafe {
            host.device
                .create_fence(&vk::FenceCreateInfo::default(), None)
        }
        .vk("vkCreateFence")?;
        host.owned.push(Owned::Fence(fence));
        slots.push(Slot {
            pool,
            cmd,
            fence,
            depth,
            depth_view,
            normal,
            normal_view,
            in_flight: false,
        });
    }

    let bounds = Aabb {
        min: DVec3::new(-3.0, -0.25, -3.0),
        max: DVec3::new(3.0, 1.6, 3.0),
    };
    // R = 0.5 (a voxel of 0.125) and the defaults: R8_UNORM, 2 slots, the cosine estimator.
    let desc = ModuleDesc::new(bounds, 0.5, WIDTH, HEIGHT);
    let readback_size = WIDTH as u64 * HEIGHT as u64 * texel_bytes(desc.output_format)?;
    let readback = host.buffer(
        "core_host AO readback",
        readback_size,
        vk::BufferUsageFlags::TRANSFER_DST,
        MemoryLocation::GpuToCpu,
    )?;

    // SAFETY: the instance, physical device, device and allocator belong together, are
    // described as created (API_VERSION, `enabled` from create_device, debug utils exactly
    // with validation), and outlive the context and module: both are dropped at the end of
    // this function, `host` after them.
    let ctx = unsafe {
        Context::from_host(HostDevice {
            entry: host.instance.entry.clone(),
            instance: host.instance.instance.clone(),
            instance_api_version: API_VERSION,
            physical_device: host.physical_device,
            device: host.device.clone(),
            enabled: host.enabled,
            queue_family: host.queue_family,
            allocator: host.allocator().clone(),
            debug_utils: validate,
        })?
    };
    let mut module = AoModule::new(&ctx, &desc)?;
    let mut objects = Vec::new();
    for (name, mesh, object_bounds, world_from_object, motion) in scene {
        let desc = ObjectDesc::solid(name, mesh, object_bounds, world_from_object, motion);
        // SAFETY: the vertex buffer is the device's, VERTEX_BUFFER, holds both meshes, and is
        // destroyed by `host` after the module.
        let id = unsafe { module.add_object(desc)? };
        objects.push(SceneObject {
            mesh,
            world_from_object,
            id,
        });
    }

    let eye = DVec3::new(3.5, 4.0, 5.0);
    let view = look_at(eye, DVec3::new(0.0, 0.2, 0.0), DVec3::Y);
    let projection = projection(50f64.to_radians(), WIDTH as f64 / HEIGHT as f64, 0.1);
    let frames = Frames {
        host: &host,
        layout,
        pipeline,
        view,
        projection,
        readback,
    };
    let mut timings = Vec::new();
    let recorded = frames.record_all(&mut module, &mut slots, &mut objects, &mut timings);
    // Whatever happened, nothing of the module may be executing when it is dropped.
    unsafe { host.device.device_wait_idle() }.vk("vkDeviceWaitIdle")?;
    recorded?;
    // The device is idle: the last frame of each slot completed, its timings are ready.
    for (s, slot) in slots.iter().enumerate() {
        if slot.in_flight {
            timings.push(module.timings(s)?);
        }
    }
    drop(module);
    drop(ctx);

    let ao: Vec<f64> = decode(desc.output_format, host.mapped(readback)?);
    Ok(Summary {
        device: device_name,
        timings,
        mean_ao: ao.iter().sum::<f64>() / ao.len() as f64,
        darker_than_0_9: ao.iter().filter(|a| **a < 0.9).count(),
        black: ao.iter().filter(|a| **a == 0.0).count(),
        pixels: ao.len(),
    })
}

fn texel_bytes(format: vk::Format) -> Result<u64> {
    match format {
        vk::Format::R8_UNORM => Ok(1),
        vk::Format::R16_UNORM => Ok(2),
        f => Err(Error::InvalidArgument(format!("AO format {f:?}"))),
    }
}

fn decode(format: vk::Format, bytes: &[u8]) -> Vec<f64> {
    if format == vk::Format::R16_UNORM {
        bytes
            .chunks_exact(2)
            .map(|c| u16::from_ne_bytes([c[0], c[1]]) as f64 / 65535.0)
            .collect()
    } else {
        bytes.iter().map(|b| *b as f64 / 255.0).collect()
    }
}

/// What every frame's recording needs from the host.
struct Frames<'a> {
    host: &'a Host,
    layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
    view: DMat4,
    projection: DMat4,
    readback: vk::Buffer,
}

impl Frames<'_> {
    fn record_all(
        &self,
        module: &mut AoModule,
        slots: &mut [Slot],
        objects: &mut [SceneObject],
        timings: &mut Vec<PassTimings>,
    ) -> Result<()> {
        let d = &self.host.device;
        for frame in 0..FRAMES {
            let s = frame as usize % SLOTS;
            let slot = &mut slots[s];
            if slot.in_flight {
                unsafe { d.wait_for_fences(&[slot.fence], true, u64::MAX) }
                    .vk("vkWaitForFences")?;
                unsafe { d.reset_fences(&[slot.fence]) }.vk("vkResetFences")?;
                slot.in_flight = false;
                // The slot's last frame completed: its timestamps are ready, before the slot
                // records again.
                timings.push(module.timings(s)?);
            }

            let mover = objects.last_mut().expect("the mover is the last object");
            mover.world_from_object = mover_at(frame);
            module.set_transform(mover.id, mover.world_from_object)?;

            let cmd = slot.cmd;
            unsafe {
                d.reset_command_pool(slot.pool, vk::CommandPoolResetFlags::empty())
                    .vk("vkResetCommandPool")?;
                let begin = vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
                d.begin_command_buffer(cmd, &begin)
                    .vk("vkBeginCommandBuffer")?;
            }
            self.record_gbuffer(cmd, slot, objects);

            // Every layout the contract accepts, one a frame: an engine picks one; cycling shows
            // each is read clean.
            let depth_layout = DEPTH_INPUT_LAYOUTS[frame as usize % DEPTH_INPUT_LAYOUTS.len()];
            let normal_layout = NORMAL_INPUT_LAYOUTS[frame as usize % NORMAL_INPUT_LAYOUTS.len()];
            pipeline_barrier(
                d,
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
            let inputs = AoInputs {
                depth: slot.depth_view,
                depth_layout,
                normal: slot.normal_view,
                normal_layout,
                normal_encoding: NormalEncoding::Xyz,
                normal_space: NormalSpace::World,
                view: self.view,
                projection: self.projection,
                reversed_z: true,
            };
            // SAFETY: `cmd` is recording, outside a render pass, goes to the context's queue;
            // the slot's previous submission completed (its fence); the views are in the
            // states `inputs` names and live in `host` until after the module.
            unsafe {
                module.begin_frame(cmd, s)?;
                module.record_frame(cmd, s, &inputs)?;
            }

            let ao = module.ao_image(s)?.image;
            // The module's colour-attachment writes of the AO before the copy (an engine's
            // compositing pass would take it to SHADER_READ_ONLY for its fragment shader).
            pipeline_barrier(
                d,
                cmd,
                &[transition(
                    ao,
                    vk::ImageAspectFlags::COLOR,
                    COLOR_ATTACHMENT,
                    COPY_SOURCE,
                )],
                &[],
            );
            if frame == FRAMES - 1 {
                self.record_readback(cmd, ao);
            }
            unsafe {
                d.end_command_buffer(cmd).vk("vkEndCommandBuffer")?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                let submit = [vk::SubmitInfo2::default().command_buffer_infos(&cmds)];
                d.queue_submit2(self.host.queue, &submit, slot.fence)
                    .vk("vkQueueSubmit2")?;
            }
            slot.in_flight = true;
            module.frame_submitted(s)?;
        }
        Ok(())
    }

    /// The host's G-buffer pass: depth and world normals of every object, cleared first.
    fn record_gbuffer(&self, cmd: vk::CommandBuffer, slot: &Slot, objects: &[SceneObject]) {
        let d = &self.host.device;
        pipeline_barrier(
            d,
            cmd,
            &[
                // The module's reads of this slot's last frame before the G-buffer overwrites
                // the images (old contents discarded).
                transition(
                    slot.depth,
                    vk::ImageAspectFlags::DEPTH,
                    READ_BY_MODULE,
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
        let extent = vk::Extent2D {
            width: WIDTH,
            height: HEIGHT,
        };
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(slot.normal_view)
            .image_layout(COLOR_ATTACHMENT.layout)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue { float32: [0.0; 4] },
            })];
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
        let area = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent,
        };
        let rendering = vk::RenderingInfo::default()
            .render_area(area)
            .layer_count(1)
            .color_attachments(&color)
            .depth_attachment(&depth);
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: WIDTH as f32,
            height: HEIGHT as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        let clip_from_world = self.projection * self.view;
        unsafe {
            d.cmd_begin_rendering(cmd, &rendering);
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, self.pipeline);
            d.cmd_set_viewport(cmd, 0, &[viewport]);
            d.cmd_set_scissor(cmd, 0, &[area]);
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
                d.cmd_push_constants(cmd, self.layout, vk::ShaderStageFlags::VERTEX, 0, &push);
                d.cmd_draw(cmd, o.mesh.count, 1, o.mesh.first, 0);
            }
            d.cmd_end_rendering(cmd);
        }
    }

    /// Copies the AO image (in COPY_SOURCE) into the readback buffer, visible to the host once
    /// the fence signals.
    fn record_readback(&self, cmd: vk::CommandBuffer, ao: vk::Image) {
        let d = &self.host.device;
        let region = vk::BufferImageCopy::default()
            .image_subresource(vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            })
            .image_extent(vk::Extent3D {
                width: WIDTH,
                height: HEIGHT,
                depth: 1,
            });
        unsafe {
            d.cmd_copy_image_to_buffer(cmd, ao, COPY_SOURCE.layout, self.readback, &[region])
        };
        // The copy's writes made available to host reads after the wait.
        let to_host = vk::BufferMemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .buffer(self.readback)
            .offset(0)
            .size(vk::WHOLE_SIZE);
        pipeline_barrier(d, cmd, &[], &[to_host]);
    }
}

fn main() {
    let mut validate = false;
    for arg in std::env::args().skip(1) {
        match arg.as_str() {
            "--validate" => validate = true,
            other => {
                eprintln!("error: unknown argument {other:?} (usage: core_host [--validate])");
                std::process::exit(2);
            }
        }
    }
    let summary = match run(validate) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    // Everything is destroyed by now: messages of the vkDestroy* calls are counted too.
    let messages = VALIDATION_MESSAGES.load(Ordering::Relaxed);
    println!("device: {}", summary.device);
    println!("frames: {FRAMES}, {SLOTS} in flight, {WIDTH}x{HEIGHT}");
    match PassTimings::median(&summary.timings).get(Pass::Ao) {
        Some(ms) => println!(
            "AO pass: {ms:.3} ms (median of {} frames)",
            summary.timings.len()
        ),
        None => println!("AO pass: no timings"),
    }
    println!(
        "last frame: mean AO {:.4}, {} of {} pixels darker than 0.9",
        summary.mean_ao, summary.darker_than_0_9, summary.pixels
    );
    if validate {
        println!("validation: {messages} messages");
    } else {
        println!("validation: off (pass --validate)");
    }
    let failure = if messages > 0 {
        Some(format!("{messages} validation messages"))
    } else if summary.darker_than_0_9 == 0 {
        Some("no pixel is darker than 0.9: the boxes occlude nothing".to_string())
    } else if summary.black == summary.pixels {
        Some("every AO pixel is black".to_string())
    } else {
        None
    };
    if let Some(f) = failure {
        eprintln!("error: {f}");
        std::process::exit(1);
    }
}
