use std::sync::Arc;

use ash::vk;

use super::device::Device;
use super::error::{GpuError, VkContext};
use super::Result;

/// A pool of GPU timestamp queries, read back in nanoseconds.
pub struct TimestampPool {
    device: Arc<Device>,
    pub(crate) raw: vk::QueryPool,
    pub(crate) count: u32,
}

impl TimestampPool {
    pub fn new(device: &Arc<Device>, count: u32) -> Result<Self> {
        if device.caps().limits.timestamp_compute_and_graphics == vk::FALSE {
            return Err(GpuError::Limit(
                "the device has no timestamps on compute queues".into(),
            ));
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(count);
        // SAFETY: valid device.
        let raw = unsafe { device.raw.create_query_pool(&info, None) }.vk("vkCreateQueryPool")?;
        Ok(TimestampPool {
            device: device.clone(),
            raw,
            count,
        })
    }

    /// Reads the first `n` timestamps (waiting for them) in nanoseconds.
    pub fn read_ns(&self, n: u32) -> Result<Vec<f64>> {
        let mut ticks = vec![0u64; n as usize];
        // SAFETY: the queries were written by a submission the caller waited for.
        unsafe {
            self.device.raw.get_query_pool_results(
                self.raw,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .vk("vkGetQueryPoolResults")?;
        let period = f64::from(self.device.caps().limits.timestamp_period);
        Ok(ticks.iter().map(|&t| t as f64 * period).collect())
    }
}

impl Drop for TimestampPool {
    fn drop(&mut self) {
        // SAFETY: readers wait for the submissions that write the pool.
        unsafe { self.device.raw.destroy_query_pool(self.raw, None) };
    }
}
