use ash::vk;

/// Errors of the Vulkan layer.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("cannot load the Vulkan loader (libvulkan.so.1): {0}")]
    Loader(String),
    #[error("{call} failed: {result}")]
    Vk {
        call: &'static str,
        result: vk::Result,
    },
    #[error("no Vulkan device{0}")]
    NoDevice(String),
    #[error("LFSN_DEVICE={0:?} matches no device; available: {1}")]
    DeviceNotFound(String, String),
    #[error("the Khronos validation layer (VK_LAYER_KHRONOS_validation) is not installed")]
    NoValidationLayer,
    #[error("device memory: {0}")]
    Memory(String),
    #[error("{0}")]
    Limit(String),
    /// The device lacks what was asked for (the caller may take another path).
    #[error("{0}")]
    Unsupported(String),
}

/// Attaches the name of the Vulkan call to a raw result.
pub(crate) trait VkContext<T> {
    fn vk(self, call: &'static str) -> Result<T, GpuError>;
}

impl<T> VkContext<T> for Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> Result<T, GpuError> {
        self.map_err(|result| GpuError::Vk { call, result })
    }
}
