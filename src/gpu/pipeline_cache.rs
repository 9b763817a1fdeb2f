use std::path::{Path, PathBuf};

use ash::vk;

use super::device::Capabilities;
use super::error::VkContext;
use super::Result;

/// A `VkPipelineCache` loaded from and saved to disk.
///
/// The file lives in the directory the settings name (none: no file), named by vendor, device
/// and driver version. Its
/// Vulkan header is checked against the device (length, version, vendor, device, cache UUID) before
/// the driver sees it: a truncated, foreign or garbled file is a miss, never an error.
pub(crate) struct PipelineCache {
    pub(crate) raw: vk::PipelineCache,
    path: Option<PathBuf>,
    /// Whether the file's contents were accepted at start-up.
    pub(crate) loaded_from_disk: bool,
}

/// Whether `data` starts with a pipeline-cache header that matches this device.
pub(crate) fn header_matches(data: &[u8], caps: &Capabilities) -> bool {
    if data.len() < 32 {
        return false;
    }
    let word = |i: usize| u32::from_le_bytes(data[i..i + 4].try_into().unwrap());
    let header_len = word(0) as usize;
    header_len >= 32
        && header_len <= data.len()
        && word(4) == vk::PipelineCacheHeaderVersion::ONE.as_raw() as u32
        && word(8) == caps.vendor_id
        && word(12) == caps.device_id
        && data[16..32] == caps.pipeline_cache_uuid
}

impl PipelineCache {
    pub(crate) fn open(
        device: &ash::Device,
        caps: &Capabilities,
        dir: Option<&Path>,
    ) -> Result<Self> {
        let path = dir.map(|d| {
            d.join(format!(
                "pipelines-{:04x}-{:04x}-{:08x}.bin",
                caps.vendor_id, caps.device_id, caps.driver_version
            ))
        });
        let data = path
            .as_ref()
            .and_then(|p| std::fs::read(p).ok())
            .filter(|d| header_matches(d, caps));
        let create = |initial: &[u8]| {
            let info = vk::PipelineCacheCreateInfo::default().initial_data(initial);
            // SAFETY: valid device; the initial data was checked against this device's header.
            unsafe { device.create_pipeline_cache(&info, None) }
        };
        let (raw, loaded) = match data.as_deref().map(create) {
            Some(Ok(raw)) => (raw, true),
            _ => (create(&[]).vk("vkCreatePipelineCache")?, false),
        };
        Ok(PipelineCache {
            raw,
            path,
            loaded_from_disk: loaded,
        })
    }

    /// Writes the cache to disk (atomically; failures only cost the next start its warm cache) and
    /// destroys it.
    ///
    /// # Safety
    /// `device` must be the device the cache was created on, with no pipeline creation in flight.
    pub(crate) unsafe fn save_and_destroy(&mut self, device: &ash::Device) {
        // SAFETY: as the caller guarantees.
        unsafe {
            if let (Some(path), Ok(data)) = (&self.path, device.get_pipeline_cache_data(self.raw)) {
                if let Some(dir) = path.parent() {
                    let _ = std::fs::create_dir_all(dir);
                }
                let _ = crate::fsio::atomic_write(path, &data);
            }
            device.destroy_pipeline_cache(self.raw, None);
        }
    }
}
