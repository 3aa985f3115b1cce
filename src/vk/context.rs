//! Instance, physical device, device, queue and the gpu-allocator: either created here and
//! destroyed together in `Drop` (standalone use), or borrowed from a host engine
//! ([`Context::from_host`]), which keeps ownership of them.

use super::validation::{messenger_create_info, ValidationLog};
use crate::error::{Error, Result, VkContext};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::ffi::{c_char, CStr};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// How to create a standalone context.
#[derive(Debug, Clone, Default)]
pub struct ContextDesc {
    /// Enable VK_LAYER_KHRONOS_validation with synchronization validation and best practices,
    /// and count its messages (see [`Context::validation`]).
    pub validate: bool,
}

/// The Vulkan objects every pass needs. Passes and resources hold an `Arc<Context>`, so the
/// device outlives everything created from it.
pub struct Context {
    /// The loaded Vulkan entry points.
    pub entry: ash::Entry,
    /// The instance (owned only when created by [`Context::new`]).
    pub instance: ash::Instance,
    /// The physical device `device` was created on.
    pub physical_device: vk::PhysicalDevice,
    /// The logical device (owned only when created by [`Context::new`]).
    pub device: ash::Device,
    /// Queue 0 of `queue_family`. The module never submits; [`OneShot`](super::commands::OneShot)
    /// submits here.
    pub queue: vk::Queue,
    /// A queue family with graphics, compute and timestamps: command pools for the module's command
    /// buffers must be of this family.
    pub queue_family: u32,
    /// The physical device's properties (limits, timestamp period, name).
    pub properties: vk::PhysicalDeviceProperties,
    allocator: ManuallyDrop<Arc<Mutex<Allocator>>>,
    /// False for a host's device: the host destroys its instance and device.
    owns_device: bool,
    debug_instance: Option<ash::ext::debug_utils::Instance>,
    pub(crate) debug_device: Option<ash::ext::debug_utils::Device>,
    messenger: vk::DebugUtilsMessengerEXT,
    validation: Option<Arc<ValidationLog>>,
    /// VK_KHR_push_descriptor's entry points: the image-space passes push their descriptors.
    pub(crate) push_descriptor: ash::khr::push_descriptor::Device,
    enabled: EnabledFeatures,
    /// Device allocations left before the next one fails (`u64::MAX`: none fails); see
    /// [`Context::fail_allocation_after`].
    #[cfg(feature = "fault-injection")]
    allocations_until_failure: AtomicU64,
    /// Bytes of the live allocations made through this context ([`Self::allocated_bytes`]).
    live_bytes: AtomicU64,
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

impl Context {
    /// Creates a standalone Vulkan 1.3 instance and device on the best device found (discrete, then
    /// integrated, then virtual, then anything such as lavapipe), with one queue and a
    /// gpu-allocator; everything is destroyed when the last `Arc` goes.
    ///
    /// # Errors
    /// [`Error::Loader`] without a Vulkan loader; [`Error::Unsupported`] when validation is asked
    /// for but its layer is not installed, or no device is Vulkan 1.3 with a graphics, compute and
    /// timestamp queue and the [`REQUIRED_FEATURES`] (plus 8 colour attachments and fragment
    /// outputs); [`Error::Vulkan`] or [`Error::Memory`] when creation fails.
    pub fn new(desc: &ContextDesc) -> Result<Arc<Self>> {
        // SAFETY: loading the system Vulkan loader; nothing else in the process unloads it.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;

        let available_ext = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk("vkEnumerateInstanceExtensionProperties")?;
        let has_ext = |name: &CStr| {
            available_ext
                .iter()
                .any(|e| e.extension_name_as_c_str() == Ok(name))
        };
        let available_layers = unsafe { entry.enumerate_instance_layer_properties() }
            .vk("vkEnumerateInstanceLayerProperties")?;
        let has_layer = available_layers
            .iter()
            .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER));
        if desc.validate && !has_layer {
            return Err(Error::Unsupported(
                "VK_LAYER_KHRONOS_validation is not installed (Debian: vulkan-validationlayers)"
                    .into(),
            ));
        }

        // Debug utils names objects and labels passes even without validation, when the loader
        // offers it; captures then read like the code.
        let debug_utils = has_ext(ash::ext::debug_utils::NAME) || desc.validate;
        let mut extensions: Vec<*const c_char> = Vec::new();
        if debug_utils {
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        if desc.validate {
            extensions.push(ash::ext::validation_features::NAME.as_ptr());
        }
        let layers: Vec<*const c_char> = if desc.validate {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            vec![]
        };

        let app = vk::ApplicationInfo::default()
            .application_name(c"slicemap-ao")
            .engine_name(c"slicemap-ao")
            .api_version(vk::API_VERSION_1_3);
        let enables = [
            vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION,
            vk::ValidationFeatureEnableEXT::BEST_PRACTICES,
        ];
        let mut features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        let validation = desc.validate.then(|| Arc::new(ValidationLog::default()));
        let log_ptr = validation.as_ref().map_or(std::ptr::null(), Arc::as_ptr);
        // Chained into instance creation too, so that vkCreateInstance/vkDestroyInstance
        // messages are counted.
        let mut messenger_info = messenger_create_info(log_ptr);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_extension_names(&extensions)
            .enabled_layer_names(&layers);
        if desc.validate {
            info = info.push_next(&mut features).push_next(&mut messenger_info);
        }
        let instance = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;
        // From here on, a failure must destroy what exists: `partial` does it.
        let mut partial = Partial {
            instance: Some(instance.clone()),
            messenger: None,
            device: None,
        };

        let debug_instance =
            debug_utils.then(|| ash::ext::debug_utils::Instance::new(&entry, &instance));
        let messenger = match (&debug_instance, desc.validate) {
            (Some(d), true) => {
                let m = unsafe {
                    d.create_debug_utils_messenger(&messenger_create_info(log_ptr), None)
                }
                .vk("vkCreateDebugUtilsMessengerEXT")?;
                partial.messenger = Some((d.clone(), m));
                m
            }
            _ => vk::DebugUtilsMessengerEXT::null(),
        };

        let (physical_device, queue_family) = pick_physical_device(&instance)?;
        let properties = unsafe { instance.get_physical_device_properties(physical_device) };
        check_features(&instance, physical_device)?;

        let (device, enabled) = create_device(&instance, physical_device, queue_family)?;
        partial.device = Some(device.clone());
        let queue = unsafe { device.get_device_queue(queue_family, 0) };

        let allocator = create_allocator(&instance, &device, physical_device)?;
        let debug_device =
            debug_utils.then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let push_descriptor = ash::khr::push_descriptor::Device::new(&instance, &device);
        partial.disarm();

        let ctx = Arc::new(Self {
            entry,
            instance,
            physical_device,
            device,
            queue,
            queue_family,
            properties,
            allocator: ManuallyDrop::new(Arc::new(Mutex::new(allocator))),
            owns_device: true,
            debug_instance,
            debug_device,
            messenger,
            validation,
            push_descriptor,
            enabled,
            #[cfg(feature = "fault-injection")]
            allocations_until_failure: AtomicU64::new(u64::MAX),
            live_bytes: AtomicU64::new(0),
        });
        Ok(ctx)
    }

    /// What the validation layer reported so far; `None` when validation is off. The log
    /// outlives the context, so that messages from its destruction (leaks) can be read after.
    pub fn validation(&self) -> Option<Arc<ValidationLog>> {
        self.validation.clone()
    }

    /// What the device was created with, as far as the module cares.
    pub fn enabled_features(&self) -> &EnabledFeatures {
        &self.enabled
    }

    /// The physical device's limits.
    pub fn limits(&self) -> &vk::PhysicalDeviceLimits {
        &self.properties.limits
    }

    /// What the device can do with `format` in optimal tiling.
    pub fn optimal_format_features(&self, format: vk::Format) -> vk::FormatFeatureFlags {
        // SAFETY: the physical device belongs to the instance, both alive as long as `self`.
        unsafe {
            self.instance
                .get_physical_device_format_properties(self.physical_device, format)
        }
        .optimal_tiling_features
    }

    pub(crate) fn allocator(&self) -> std::sync::MutexGuard<'_, Allocator> {
        // Poisoning only follows a panic elsewhere; the allocator's state is still consistent.
        self.allocator.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A test hook (feature `fault-injection`): after `allocations` more device allocations
    /// through this context, the next one fails with [`Error::Memory`], as when the device runs
    /// out of memory (then none fails again); `None` turns it off. For checking that every call
    /// that allocates recovers from failing at any of its allocations.
    #[cfg(feature = "fault-injection")]
    pub fn fail_allocation_after(&self, allocations: Option<u64>) {
        self.allocations_until_failure
            .store(allocations.unwrap_or(u64::MAX), Ordering::SeqCst);
    }

    /// Whether the allocation about to be made is the one `fail_allocation_after` set to fail
    /// (never without the feature `fault-injection`).
    #[cfg(not(feature = "fault-injection"))]
    pub(crate) fn allocation_fails(&self) -> bool {
        false
    }

    /// Whether the allocation about to be made is the one [`Self::fail_allocation_after`]
    /// set to fail.
    #[cfg(feature = "fault-injection")]
    pub(crate) fn allocation_fails(&self) -> bool {
        let left = self.allocations_until_failure.load(Ordering::SeqCst);
        if left == u64::MAX {
            return false;
        }
        let next = if left == 0 { u64::MAX } else { left - 1 };
        self.allocations_until_failure.store(next, Ordering::SeqCst);
        left == 0
    }

    /// Bytes of the device allocations made through this context and alive now, at the sizes
    /// their resources required (gpu-allocator's report adds placement padding, which depends
    /// on where each landed; a host allocator's own allocations are not counted).
    pub fn allocated_bytes(&self) -> u64 {
        self.live_bytes.load(Ordering::SeqCst)
    }

    /// Counts an allocation of `bytes` made (`made`) or freed.
    pub(crate) fn count_allocation(&self, bytes: u64, made: bool) {
        if made {
            self.live_bytes.fetch_add(bytes, Ordering::SeqCst);
        } else {
            self.live_bytes.fetch_sub(bytes, Ordering::SeqCst);
        }
    }

    /// The device's name, for reports.
    pub fn device_name(&self) -> String {
        self.properties
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        if !self.owns_device {
            // The host's device and allocator stay alive; only our reference goes.
            unsafe { ManuallyDrop::drop(&mut self.allocator) };
            return;
        }
        unsafe {
            let _ = self.device.device_wait_idle();
            // The allocator frees its memory blocks through the device, so it goes first.
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some(d) = &self.debug_instance {
                if self.messenger != vk::DebugUtilsMessengerEXT::null() {
                    d.destroy_debug_utils_messenger(self.messenger, None);
                }
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// A host engine's Vulkan objects, borrowed by [`Context::from_host`].
///
/// The device must be Vulkan 1.3 (instance and device) with the features and extension of
/// [`REQUIRED_FEATURES`] enabled ([`EnabledFeatures::REQUIRED`] is the value to pass), and a
/// queue of `queue_family` must support graphics, compute and timestamps. Vulkan cannot be asked what a device was created with, so the host says it
/// (`instance_api_version`, `enabled`).
pub struct HostDevice {
    /// The host's Vulkan entry points.
    pub entry: ash::Entry,
    /// The host's instance.
    pub instance: ash::Instance,
    /// `VkApplicationInfo::apiVersion` the host created `instance` with (at least 1.3: with
    /// less, 1.3 entry points are not there).
    pub instance_api_version: u32,
    /// The physical device of `device`.
    pub physical_device: vk::PhysicalDevice,
    /// The host's device.
    pub device: ash::Device,
    /// What the host enabled in `vkCreateDevice`.
    pub enabled: EnabledFeatures,
    /// The family of the queue the host submits the module's work on (graphics, compute and
    /// timestamps).
    pub queue_family: u32,
    /// The host's allocator, shared: the module allocates its images from it.
    pub allocator: Arc<Mutex<Allocator>>,
    /// Whether the host enabled VK_EXT_debug_utils on its instance (the module then names its
    /// objects and labels its passes).
    pub debug_utils: bool,
}

/// The device features and extension the module reads, as a host enabled them at
/// `vkCreateDevice` (see [`HostDevice`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EnabledFeatures {
    /// `logicOp` (Vulkan 1.0).
    pub logic_op: bool,
    /// `shaderStorageImageExtendedFormats` (Vulkan 1.0).
    pub shader_storage_image_extended_formats: bool,
    /// `hostQueryReset` (Vulkan 1.2).
    pub host_query_reset: bool,
    /// `dynamicRendering` (Vulkan 1.3).
    pub dynamic_rendering: bool,
    /// `synchronization2` (Vulkan 1.3).
    pub synchronization2: bool,
    /// `maintenance4` (Vulkan 1.3).
    pub maintenance4: bool,
    /// The device extension VK_KHR_push_descriptor.
    pub push_descriptor: bool,
    /// `fragmentStoresAndAtomics` (optional: only
    /// [`ModuleDesc::count_loads`](crate::ModuleDesc::count_loads) needs it).
    pub fragment_stores_and_atomics: bool,
}

impl EnabledFeatures {
    /// Everything the module needs, without the optional `fragmentStoresAndAtomics`.
    pub const REQUIRED: Self = Self {
        logic_op: true,
        shader_storage_image_extended_formats: true,
        host_query_reset: true,
        dynamic_rendering: true,
        synchronization2: true,
        maintenance4: true,
        push_descriptor: true,
        fragment_stores_and_atomics: false,
    };

    /// The names of the required features and extension this leaves out.
    pub fn missing(&self) -> Vec<&'static str> {
        let mut missing: Vec<&str> = FEATURES
            .iter()
            .filter(|f| !(f.enabled)(self))
            .map(|f| f.name)
            .collect();
        if !self.push_descriptor {
            missing.push(PUSH_DESCRIPTOR);
        }
        missing
    }
}

/// The feature blocks the required features live in, as queried and as enabled.
#[derive(Default)]
struct FeatureBlocks {
    v10: vk::PhysicalDeviceFeatures,
    v12: vk::PhysicalDeviceVulkan12Features<'static>,
    v13: vk::PhysicalDeviceVulkan13Features<'static>,
}

/// One required device feature: its Vulkan name, its bit in the feature blocks, and its flag
/// in [`EnabledFeatures`].
struct Feature {
    name: &'static str,
    bit: fn(&mut FeatureBlocks) -> &mut vk::Bool32,
    enabled: fn(&EnabledFeatures) -> bool,
}

/// The required device features: support checks, device creation, [`EnabledFeatures::missing`]
/// and [`REQUIRED_FEATURES`] all read this table.
const FEATURES: [Feature; 6] = [
    Feature {
        name: "logicOp",
        bit: |b| &mut b.v10.logic_op,
        enabled: |e| e.logic_op,
    },
    Feature {
        name: "shaderStorageImageExtendedFormats",
        bit: |b| &mut b.v10.shader_storage_image_extended_formats,
        enabled: |e| e.shader_storage_image_extended_formats,
    },
    Feature {
        name: "hostQueryReset",
        bit: |b| &mut b.v12.host_query_reset,
        enabled: |e| e.host_query_reset,
    },
    Feature {
        name: "dynamicRendering",
        bit: |b| &mut b.v13.dynamic_rendering,
        enabled: |e| e.dynamic_rendering,
    },
    Feature {
        name: "synchronization2",
        bit: |b| &mut b.v13.synchronization2,
        enabled: |e| e.synchronization2,
    },
    Feature {
        name: "maintenance4",
        bit: |b| &mut b.v13.maintenance4,
        enabled: |e| e.maintenance4,
    },
];

/// The one required device extension.
const PUSH_DESCRIPTOR: &str = "VK_KHR_push_descriptor";

const REQUIRED_NAMES: [&str; FEATURES.len() + 1] = {
    let mut names = [PUSH_DESCRIPTOR; FEATURES.len() + 1];
    let mut i = 0;
    while i < FEATURES.len() {
        names[i] = FEATURES[i].name;
        i += 1;
    }
    names
};

/// Device features (and the one extension) the module needs, by their Vulkan names.
pub const REQUIRED_FEATURES: &[&str] = &REQUIRED_NAMES;

impl Context {
    /// Wraps a host engine's instance, device and allocator. Nothing is created but function
    /// tables; dropping the context destroys nothing of the host's.
    ///
    /// # Errors
    /// [`Error::Unsupported`] when the instance's API version, the physical device's or what
    /// the host enabled falls short of [`HostDevice`]'s list, or the queue family cannot do
    /// graphics, compute and timestamps; [`Error::InvalidArgument`] for a queue family that
    /// does not exist.
    ///
    /// # Safety
    /// The caller promises that `host.instance`, `host.physical_device` and `host.device` are
    /// valid and belong together (the device created on that physical device of that
    /// instance, with a queue of `queue_family`), that `instance_api_version` and `enabled` are
    /// what the instance and device were created with, that the allocator was created for
    /// that device, and that the instance, device and allocator stay alive until every clone of
    /// the returned context, and everything created from it, has been dropped.
    pub unsafe fn from_host(host: HostDevice) -> Result<Arc<Self>> {
        if host.instance_api_version < vk::API_VERSION_1_3 {
            return Err(Error::Unsupported(format!(
                "the host's instance was created for Vulkan {}.{}: the module needs 1.3",
                vk::api_version_major(host.instance_api_version),
                vk::api_version_minor(host.instance_api_version)
            )));
        }
        let props = unsafe {
            host.instance
                .get_physical_device_properties(host.physical_device)
        };
        if props.api_version < vk::API_VERSION_1_3 {
            return Err(Error::Unsupported(
                "the host's device is not Vulkan 1.3".into(),
            ));
        }
        let missing = host.enabled.missing();
        if !missing.is_empty() {
            return Err(Error::Unsupported(format!(
                "the host's device was created without {}",
                missing.join(", ")
            )));
        }
        check_features(&host.instance, host.physical_device)?;
        let families = unsafe {
            host.instance
                .get_physical_device_queue_family_properties(host.physical_device)
        };
        let family = families.get(host.queue_family as usize).ok_or_else(|| {
            Error::InvalidArgument(format!("no queue family {}", host.queue_family))
        })?;
        if !family
            .queue_flags
            .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
            || family.timestamp_valid_bits == 0
        {
            return Err(Error::Unsupported(format!(
                "queue family {} must do graphics, compute and timestamps",
                host.queue_family
            )));
        }
        let queue = unsafe { host.device.get_device_queue(host.queue_family, 0) };
        let debug_device = host
            .debug_utils
            .then(|| ash::ext::debug_utils::Device::new(&host.instance, &host.device));
        let push_descriptor = ash::khr::push_descriptor::Device::new(&host.instance, &host.device);
        Ok(Arc::new(Self {
            entry: host.entry,
            instance: host.instance,
            physical_device: host.physical_device,
            device: host.device,
            queue,
            queue_family: host.queue_family,
            properties: props,
            allocator: ManuallyDrop::new(host.allocator),
            owns_device: false,
            debug_instance: None,
            debug_device,
            messenger: vk::DebugUtilsMessengerEXT::null(),
            validation: None,
            push_descriptor,
            enabled: host.enabled,
            #[cfg(feature = "fault-injection")]
            allocations_until_failure: AtomicU64::new(u64::MAX),
            live_bytes: AtomicU64::new(0),
        }))
    }
}

/// Creates a device on `physical_device` with one queue of `queue_family` and the features and
/// extension the module needs ([`REQUIRED_FEATURES`]), and `fragmentStoresAndAtomics` where the
/// device has it (for [`ModuleDesc::count_loads`](crate::ModuleDesc::count_loads)): for hosts
/// that create their device for it. Returns the device and what it enabled (for
/// [`HostDevice::enabled`]).
///
/// # Errors
/// [`Error::Unsupported`] when the device lacks VK_KHR_push_descriptor; [`Error::Vulkan`] when
/// creation fails.
pub fn create_device(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    queue_family: u32,
) -> Result<(ash::Device, EnabledFeatures)> {
    let extensions = unsafe { instance.enumerate_device_extension_properties(physical_device) }
        .vk("vkEnumerateDeviceExtensionProperties")?;
    let push_descriptor = ash::khr::push_descriptor::NAME;
    if !extensions
        .iter()
        .any(|e| e.extension_name_as_c_str() == Ok(push_descriptor))
    {
        return Err(Error::Unsupported(
            "the device lacks VK_KHR_push_descriptor (the AO passes push their descriptors)".into(),
        ));
    }
    let extension_names = [push_descriptor.as_ptr()];
    let priorities = [1.0f32];
    let queue_info = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(queue_family)
        .queue_priorities(&priorities)];
    // fragmentStoresAndAtomics only where supported: the profiling load counter needs it
    // (`ModuleDesc::count_loads`), nothing else does.
    let supported = unsafe { instance.get_physical_device_features(physical_device) };
    let mut blocks = FeatureBlocks::default();
    for f in &FEATURES {
        *(f.bit)(&mut blocks) = vk::TRUE;
    }
    blocks.v10.fragment_stores_and_atomics = supported.fragment_stores_and_atomics;
    let FeatureBlocks {
        v10,
        mut v12,
        mut v13,
    } = blocks;
    let device_info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queue_info)
        .enabled_extension_names(&extension_names)
        .enabled_features(&v10)
        .push_next(&mut v12)
        .push_next(&mut v13);
    let device = unsafe { instance.create_device(physical_device, &device_info, None) }
        .vk("vkCreateDevice")?;
    let enabled = EnabledFeatures {
        fragment_stores_and_atomics: supported.fragment_stores_and_atomics == vk::TRUE,
        ..EnabledFeatures::REQUIRED
    };
    Ok((device, enabled))
}

/// A gpu-allocator for `device`, as the module uses it (no buffer device address).
pub fn create_allocator(
    instance: &ash::Instance,
    device: &ash::Device,
    physical_device: vk::PhysicalDevice,
) -> Result<Allocator> {
    Allocator::new(&AllocatorCreateDesc {
        instance: instance.clone(),
        device: device.clone(),
        physical_device,
        debug_settings: Default::default(),
        buffer_device_address: false,
        allocation_sizes: Default::default(),
    })
    .map_err(|e| Error::Memory(e.to_string()))
}

/// Destroys what a failed `Context::new` created so far.
struct Partial {
    instance: Option<ash::Instance>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    device: Option<ash::Device>,
}

impl Partial {
    /// Creation succeeded: the context owns everything now.
    fn disarm(&mut self) {
        // Field by field: assigning `*self` would run this type's Drop on the old value.
        self.instance = None;
        self.messenger = None;
        self.device = None;
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        unsafe {
            if let Some(d) = self.device.take() {
                d.destroy_device(None);
            }
            if let Some((d, m)) = self.messenger.take() {
                d.destroy_debug_utils_messenger(m, None);
            }
            if let Some(i) = self.instance.take() {
                i.destroy_instance(None);
            }
        }
    }
}

/// Prefers a discrete GPU, then an integrated one, then anything (lavapipe); the queue family
/// must do graphics and compute and write timestamps.
fn pick_physical_device(instance: &ash::Instance) -> Result<(vk::PhysicalDevice, u32)> {
    let devices =
        unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    let rank = |t: vk::PhysicalDeviceType| match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        _ => 3,
    };
    let mut best: Option<(u32, vk::PhysicalDevice, u32)> = None;
    for pd in devices {
        let props = unsafe { instance.get_physical_device_properties(pd) };
        if props.api_version < vk::API_VERSION_1_3 {
            continue;
        }
        let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
        let family = families.iter().position(|f| {
            f.queue_flags
                .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
                && f.timestamp_valid_bits > 0
        });
        if let Some(family) = family {
            let r = rank(props.device_type);
            if best.is_none_or(|(br, _, _)| r < br) {
                best = Some((r, pd, family as u32));
            }
        }
    }
    best.map(|(_, pd, f)| (pd, f)).ok_or_else(|| {
        Error::Unsupported(
            "no Vulkan 1.3 device with a graphics+compute queue that writes timestamps (Debian: mesa-vulkan-drivers)"
                .into(),
        )
    })
}

fn check_features(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Result<()> {
    let mut blocks = FeatureBlocks::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default()
        .push_next(&mut blocks.v12)
        .push_next(&mut blocks.v13);
    unsafe { instance.get_physical_device_features2(pd, &mut f2) };
    blocks.v10 = f2.features;
    let props = unsafe { instance.get_physical_device_properties(pd) };
    let mut missing = Vec::new();
    let mut need = |ok: bool, name: &str| {
        if !ok {
            missing.push(name.to_owned());
        }
    };
    for f in &FEATURES {
        need(*(f.bit)(&mut blocks) == vk::TRUE, f.name);
    }
    need(
        props.limits.max_color_attachments >= 8,
        "8 colour attachments",
    );
    need(
        props.limits.max_fragment_output_attachments >= 8,
        "8 fragment outputs",
    );
    if missing.is_empty() {
        Ok(())
    } else {
        Err(Error::Unsupported(format!(
            "missing {}",
            missing.join(", ")
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_required_value_enables_every_required_feature() {
        assert!(EnabledFeatures::REQUIRED.missing().is_empty());
        assert_eq!(EnabledFeatures::default().missing(), REQUIRED_FEATURES);
        assert_eq!(REQUIRED_FEATURES.len(), 7);
    }
}
