//! The core's Vulkan resources, for tools and tests that create their own images and buffers
//! and read results back: owning buffers and images (freed on drop), a reusable
//! submit-and-wait command buffer, and barriers described as the access before and after.
//! Recording into a command buffer stays behind `unsafe`: the barrier values are recorded
//! through ash, the copies through the resources' `unsafe fn`s.

pub use crate::vk::barrier::{buffer as buffer_barrier, image as image_barrier, Access};
pub use crate::vk::commands::OneShot;
pub use crate::vk::resources::{Buffer, Image, ImageDesc};
pub use crate::vk::validation::messenger_create_info;

impl Image {
    /// The image as a target for the module's AO (its whole view).
    pub fn ao_target(&self) -> crate::AoTarget {
        crate::AoTarget::of(self)
    }
}
