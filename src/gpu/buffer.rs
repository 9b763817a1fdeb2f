use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::device::Device;
use super::error::{GpuError, VkContext};
use super::pipeline::TexelFormat;
use super::Result;

/// What a buffer is for, which decides where its memory lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BufferUsage {
    /// Read and written by kernels; filled and read back through staging copies.
    Storage,
    /// Host-visible memory for uploads to the device.
    Upload,
    /// Host-visible memory for reading results back.
    Readback,
}

/// A `VkBuffer` and its gpu-allocator allocation, freed together in `Drop`.
pub struct Buffer {
    device: Arc<Device>,
    pub(crate) raw: vk::Buffer,
    allocation: Option<Allocation>,
    size: u64,
    // Texel views of the whole buffer, made on first use by a kernel that reads it as texels.
    views: Mutex<Vec<(TexelFormat, vk::BufferView)>>,
}

impl Buffer {
    /// A buffer of `size` bytes (at least 4), storage and transfer capable.
    pub fn new(device: &Arc<Device>, name: &str, size: u64, usage: BufferUsage) -> Result<Self> {
        let size = size.max(4).next_multiple_of(4);
        let vk_usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::UNIFORM_BUFFER
            | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST;
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(vk_usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.raw.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { device.raw.get_buffer_memory_requirements(raw) };
        let location = match usage {
            BufferUsage::Storage => MemoryLocation::GpuOnly,
            BufferUsage::Upload => MemoryLocation::CpuToGpu,
            BufferUsage::Readback => MemoryLocation::GpuToCpu,
        };
        let allocation = device.allocator().allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear: true,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        });
        let allocation = match allocation {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: the buffer is unbound and unused.
                unsafe { device.raw.destroy_buffer(raw, None) };
                return Err(GpuError::Memory(format!("{name} ({size} bytes): {e}")));
            }
        };
        // SAFETY: the allocation satisfies the buffer's requirements and is bound once.
        let bound = unsafe {
            device
                .raw
                .bind_buffer_memory(raw, allocation.memory(), allocation.offset())
        };
        let buffer = Buffer {
            device: device.clone(),
            raw,
            allocation: Some(allocation),
            size,
            views: Mutex::new(Vec::new()),
        };
        bound.vk("vkBindBufferMemory")?;
        Ok(buffer)
    }

    /// A buffer whose memory another owner allocated and bound (exported memory): this value
    /// destroys the buffer, and its owner frees the memory after that.
    pub(crate) fn bound_elsewhere(device: &Arc<Device>, raw: vk::Buffer, size: u64) -> Self {
        Buffer {
            device: device.clone(),
            raw,
            allocation: None,
            size,
            views: Mutex::new(Vec::new()),
        }
    }

    /// Size in bytes.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// A view of the buffer's texels in `format` (as many whole texels as fit, up to the
    /// device's limit), made once and kept until the buffer goes.
    pub(crate) fn texel_view(&self, format: TexelFormat) -> Result<vk::BufferView> {
        let mut views = self.views.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, v)) = views.iter().find(|(f, _)| *f == format) {
            return Ok(*v);
        }
        let texels = self.size / format.bytes();
        let max = u64::from(self.device.caps().limits.max_texel_buffer_elements);
        if texels > max {
            return Err(GpuError::Limit(format!(
                "a buffer of {texels} {format:?} texels exceeds the device's texel-buffer limit of {max}"
            )));
        }
        let info = vk::BufferViewCreateInfo::default()
            .buffer(self.raw)
            .format(format.vk())
            .offset(0)
            .range(texels * format.bytes());
        // SAFETY: the buffer is alive and was created with UNIFORM_TEXEL_BUFFER usage; the
        // device supports the format for texel buffers (checked when it was chosen).
        let view =
            unsafe { self.device.raw.create_buffer_view(&info, None) }.vk("vkCreateBufferView")?;
        views.push((format, view));
        Ok(view)
    }

    /// The mapped bytes of a host-visible buffer.
    pub fn mapped(&self) -> Option<&[u8]> {
        self.allocation.as_ref().and_then(|a| a.mapped_slice())
    }

    /// The mapped bytes of a host-visible buffer, writable.
    pub fn mapped_mut(&mut self) -> Option<&mut [u8]> {
        self.allocation.as_mut().and_then(|a| a.mapped_slice_mut())
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: owners keep buffers alive until the work that uses them has completed (every
        // submission is waited on before its resources go); views go before their buffer.
        unsafe {
            for (_, view) in self
                .views
                .get_mut()
                .unwrap_or_else(|e| e.into_inner())
                .drain(..)
            {
                self.device.raw.destroy_buffer_view(view, None);
            }
            self.device.raw.destroy_buffer(self.raw, None);
        }
        if let Some(a) = self.allocation.take() {
            let _ = self.device.allocator().free(a);
        }
    }
}

/// The buffer in `slot`, replaced by a new one when it holds fewer than `bytes` (owners keep
/// their buffers from one job to the next and grow them when a job needs more).
pub(crate) fn grown<'a>(
    slot: &'a mut Option<Buffer>,
    device: &Arc<Device>,
    name: &str,
    bytes: u64,
    usage: BufferUsage,
) -> Result<&'a mut Buffer> {
    if slot.as_ref().is_none_or(|b| b.size() < bytes) {
        *slot = None;
        *slot = Some(Buffer::new(device, name, bytes, usage)?);
    }
    Ok(slot.as_mut().expect("just filled"))
}

/// Copies a device buffer into host memory (one submission, waited for).
pub fn read_buffer(device: &Arc<Device>, buffer: &Buffer) -> Result<Vec<u8>> {
    let mut readback = Buffer::new(device, "readback", buffer.size(), BufferUsage::Readback)?;
    let mut timeline = super::Timeline::new(device)?;
    let mut cmds = super::Commands::new(device)?;
    cmds.begin()?.copy(buffer, 0, &readback, 0, buffer.size());
    cmds.submit_and_wait(&mut timeline)?;
    let map = readback
        .mapped_mut()
        .ok_or_else(|| GpuError::Memory("readback memory is not host-visible".into()))?;
    Ok(map.to_vec())
}

/// Uploads bytes into a new storage buffer (one submission, waited for).
pub fn upload_buffer(device: &Arc<Device>, name: &str, bytes: &[u8]) -> Result<Buffer> {
    let buffer = Buffer::new(device, name, bytes.len() as u64, BufferUsage::Storage)?;
    write_buffer(device, &buffer, bytes)?;
    Ok(buffer)
}

/// Overwrites the start of a storage buffer with `bytes` (one submission, waited for).
pub fn write_buffer(device: &Arc<Device>, buffer: &Buffer, bytes: &[u8]) -> Result<()> {
    let mut staging = Buffer::new(device, "staging", bytes.len() as u64, BufferUsage::Upload)?;
    let map = staging
        .mapped_mut()
        .ok_or_else(|| GpuError::Memory("staging memory is not host-visible".into()))?;
    map[..bytes.len()].copy_from_slice(bytes);
    let mut timeline = super::Timeline::new(device)?;
    let mut cmds = super::Commands::new(device)?;
    let size = staging.size().min(buffer.size());
    cmds.begin()?.copy(&staging, 0, buffer, 0, size);
    cmds.submit_and_wait(&mut timeline)?;
    Ok(())
}
