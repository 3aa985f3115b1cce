//! Vulkan plumbing shared by every pass: context, memory, barriers, timestamps, debug names,
//! validation. Nothing here knows about slicemaps.

pub mod barrier;
pub mod commands;
mod context;
mod debug;
pub mod pipeline;
pub mod resources;
pub mod timestamps;
pub mod validation;

pub use context::{
    create_allocator, create_device, Context, ContextDesc, EnabledFeatures, HostDevice,
    REQUIRED_FEATURES,
};
