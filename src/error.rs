use ash::vk;

/// Everything the library can fail with. Messages are one line, meant for a user.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("Vulkan loader: {0}")]
    Loader(String),
    #[error("{call} failed: {result}")]
    Vulkan {
        call: &'static str,
        result: vk::Result,
    },
    #[error("no Vulkan device has what slicemap-ao needs: {0}")]
    Unsupported(String),
    #[error("GPU memory: {0}")]
    Memory(String),
    #[error("scene: {0}")]
    Scene(String),
    #[error("grid: {0}")]
    Grid(String),
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
}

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
