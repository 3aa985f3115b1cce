//! The crate's error type: every fallible call returns [`Result`].

use ash::vk;

/// Everything the library can fail with. Messages are one line, meant for a user.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The Vulkan loader could not be loaded.
    #[error("Vulkan loader: {0}")]
    Loader(String),
    /// A Vulkan call failed.
    #[error("{call} failed: {result}")]
    Vulkan {
        /// The Vulkan function, e.g. `"vkCreateImage"`.
        call: &'static str,
        /// What it returned.
        result: vk::Result,
    },
    /// No usable device, or the host's device lacks a required version, feature, queue or layer.
    #[error("no Vulkan device has what slicemap-ao needs: {0}")]
    Unsupported(String),
    /// GPU memory allocation failed, or a buffer that is not host-visible was mapped.
    #[error("GPU memory: {0}")]
    Memory(String),
    /// The scene is empty, malformed or unknown, or its bounds are not a finite box.
    #[error("scene: {0}")]
    Scene(String),
    /// The voxel grid does not fit the slicemap's or the device's limits; the message names a
    /// radius that fits.
    #[error("grid: {0}")]
    Grid(String),
    /// An argument is out of range or inconsistent (the message says which).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// Reading or writing a file failed: `path` and what went wrong.
    #[error("{path}: {message}")]
    Io {
        /// The file (or, for a shader, its name).
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Attaches the name of the Vulkan call to a `vk::Result` error.
pub(crate) trait VkContext<T> {
    fn vk(self, call: &'static str) -> Result<T>;
}

impl<T> VkContext<T> for std::result::Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> Result<T> {
        self.map_err(|result| Error::Vulkan { call, result })
    }
}
