use std::sync::Arc;

use ash::vk;

use super::device::Device;
use super::error::VkContext;
use super::Result;

/// A timeline semaphore: submissions signal increasing values, and the host or later
/// submissions wait for a value.
pub struct Timeline {
    device: Arc<Device>,
    pub(crate) raw: vk::Semaphore,
    last: u64,
}

impl Timeline {
    pub fn new(device: &Arc<Device>) -> Result<Self> {
        let mut ty = vk::SemaphoreTypeCreateInfo::default()
            .semaphore_type(vk::SemaphoreType::TIMELINE)
            .initial_value(0);
        let info = vk::SemaphoreCreateInfo::default().push_next(&mut ty);
        // SAFETY: valid device with timeline semaphores enabled.
        let raw = unsafe { device.raw.create_semaphore(&info, None) }.vk("vkCreateSemaphore")?;
        Ok(Timeline {
            device: device.clone(),
            raw,
            last: 0,
        })
    }

    /// The next value to signal, reserved.
    pub fn next_value(&mut self) -> u64 {
        self.last += 1;
        self.last
    }

    /// The value last reserved.
    pub fn last_value(&self) -> u64 {
        self.last
    }

    /// The value the device has reached.
    pub fn value(&self) -> Result<u64> {
        // SAFETY: valid timeline semaphore of this device.
        unsafe { self.device.raw.get_semaphore_counter_value(self.raw) }
            .vk("vkGetSemaphoreCounterValue")
    }

    /// Blocks until the device has signalled `value`.
    pub fn wait(&self, value: u64) -> Result<()> {
        let sems = [self.raw];
        let values = [value];
        let info = vk::SemaphoreWaitInfo::default()
            .semaphores(&sems)
            .values(&values);
        // SAFETY: valid semaphore; a finite but generous timeout turns a hang into an error.
        unsafe { self.device.raw.wait_semaphores(&info, 600_000_000_000) }.vk("vkWaitSemaphores")
    }
}

impl Drop for Timeline {
    fn drop(&mut self) {
        // SAFETY: wait for every signal we reserved so no pending submission refers to it.
        unsafe {
            let _ = self.wait(self.last);
            self.device.raw.destroy_semaphore(self.raw, None);
        }
    }
}
