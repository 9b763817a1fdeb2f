//! Memory shared with another API or process without copies: a host-visible buffer in its own
//! allocation, exported as an opaque POSIX file descriptor (`VK_KHR_external_memory_fd`), and
//! the importing side, as a compositor on the same device would map it; and a binary semaphore
//! exported the same way (`VK_KHR_external_semaphore_fd`), signalled when a frame is written,
//! which an importer waits on before it reads.

use std::sync::Arc;

use ash::vk;

use super::buffer::Buffer;
use super::device::Device;
use super::error::{GpuError, VkContext};
use super::Result;

const HANDLE: vk::ExternalMemoryHandleTypeFlags = vk::ExternalMemoryHandleTypeFlags::OPAQUE_FD;

/// What an importer needs besides the descriptor: the allocation's size, its memory type and
/// the device it must be imported on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExportInfo {
    pub allocation_size: u64,
    pub memory_type_index: u32,
    pub device_uuid: [u8; 16],
    pub driver_uuid: [u8; 16],
}

/// A buffer and its dedicated, mapped memory, exportable as a file descriptor; freed in `Drop`.
pub struct ExportedMemory {
    device: Arc<Device>,
    /// Bound to `memory`; taken and destroyed before the memory is freed.
    buffer: Option<Buffer>,
    memory: vk::DeviceMemory,
    mapped: *mut u8,
    size: usize,
    info: ExportInfo,
}

// SAFETY: the mapping is owned by this value and only reached through `&mut self` (writes) or
// `&self` (reads); Vulkan handles may move between threads.
unsafe impl Send for ExportedMemory {}

/// The host-visible, coherent memory type of `bits` (device-local preferred).
fn host_visible_type(device: &Device, bits: u32) -> Option<u32> {
    let mem = &device.caps().memory;
    let want = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
    let fits = |i: u32, flags: vk::MemoryPropertyFlags| {
        bits & (1 << i) != 0 && mem.memory_types[i as usize].property_flags.contains(flags)
    };
    let count = mem.memory_type_count;
    (0..count)
        .find(|&i| fits(i, want | vk::MemoryPropertyFlags::DEVICE_LOCAL))
        .or_else(|| (0..count).find(|&i| fits(i, want)))
}

fn unsupported(device: &Device) -> GpuError {
    GpuError::Unsupported(format!(
        "{} offers no VK_KHR_external_memory_fd",
        device.caps().name
    ))
}

impl ExportedMemory {
    /// `size` bytes of exportable memory, mapped; an `Unsupported` error where the device
    /// cannot export memory.
    pub fn new(device: &Arc<Device>, size: usize) -> Result<Self> {
        if !device.caps().external_memory_fd {
            return Err(unsupported(device));
        }
        let bytes = size.max(4) as u64;
        let mut external = vk::ExternalMemoryBufferCreateInfo::default().handle_types(HANDLE);
        let info = vk::BufferCreateInfo::default()
            .size(bytes)
            .usage(vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .push_next(&mut external);
        // SAFETY: valid device; the info chain lives across the call.
        let buffer = unsafe { device.raw.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let destroy_buffer = |e: GpuError| {
            // SAFETY: the buffer was created above and nothing uses it.
            unsafe { device.raw.destroy_buffer(buffer, None) };
            e
        };
        // SAFETY: `buffer` was just created on this device.
        let req = unsafe { device.raw.get_buffer_memory_requirements(buffer) };
        let memory_type_index = host_visible_type(device, req.memory_type_bits)
            .ok_or_else(|| {
                GpuError::Unsupported(
                    "no host-visible memory type can back an exported buffer".into(),
                )
            })
            .map_err(destroy_buffer)?;
        let mut export = vk::ExportMemoryAllocateInfo::default().handle_types(HANDLE);
        let mut dedicated = vk::MemoryDedicatedAllocateInfo::default().buffer(buffer);
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(req.size)
            .memory_type_index(memory_type_index)
            .push_next(&mut export)
            .push_next(&mut dedicated);
        // SAFETY: valid device; the info chain lives across the call.
        let memory = unsafe { device.raw.allocate_memory(&alloc, None) }
            .vk("vkAllocateMemory")
            .map_err(destroy_buffer)?;
        // SAFETY: fresh buffer and memory of this device; the memory is host visible.
        let mapped = unsafe {
            device
                .raw
                .bind_buffer_memory(buffer, memory, 0)
                .vk("vkBindBufferMemory")
                .and_then(|_| {
                    device
                        .raw
                        .map_memory(memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty())
                        .vk("vkMapMemory")
                })
        };
        let mapped = match mapped {
            Ok(p) => p.cast::<u8>(),
            Err(e) => {
                // SAFETY: nothing uses the memory yet.
                unsafe { device.raw.free_memory(memory, None) };
                return Err(destroy_buffer(e));
            }
        };
        let caps = device.caps();
        Ok(ExportedMemory {
            device: device.clone(),
            buffer: Some(Buffer::bound_elsewhere(device, buffer, bytes)),
            memory,
            mapped,
            size,
            info: ExportInfo {
                allocation_size: req.size,
                memory_type_index,
                device_uuid: caps.device_uuid,
                driver_uuid: caps.driver_uuid,
            },
        })
    }

    pub fn info(&self) -> ExportInfo {
        self.info
    }

    /// The memory as a storage buffer, for a kernel to write a frame into.
    pub fn buffer(&self) -> &Buffer {
        self.buffer.as_ref().expect("taken only in Drop")
    }

    /// Bytes a frame may fill.
    pub fn frame_bytes(&self) -> usize {
        self.size
    }

    /// The first `size` bytes, to write a frame into.
    pub fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: the mapping covers the whole allocation (at least `size` bytes) and lives as
        // long as `self`; `&mut self` makes this the only reference.
        unsafe { std::slice::from_raw_parts_mut(self.mapped, self.size) }
    }

    /// A new file descriptor of the memory; the caller owns (and closes) it.
    pub fn export_fd(&self) -> Result<i32> {
        let ext = ash::khr::external_memory_fd::Device::new(
            &self.device.instance().raw,
            &self.device.raw,
        );
        let info = vk::MemoryGetFdInfoKHR::default()
            .memory(self.memory)
            .handle_type(HANDLE);
        // SAFETY: the memory was allocated exportable as an opaque descriptor.
        unsafe { ext.get_memory_fd(&info) }.vk("vkGetMemoryFdKHR")
    }
}

impl Drop for ExportedMemory {
    fn drop(&mut self) {
        // The buffer first (its Drop destroys it), then the memory it was bound to.
        self.buffer = None;
        // SAFETY: no submission uses the memory (every one that wrote it was waited for);
        // importers hold their own reference to it.
        unsafe {
            self.device.raw.unmap_memory(self.memory);
            self.device.raw.free_memory(self.memory, None);
        }
    }
}

/// Memory imported from a descriptor `ExportedMemory` gave, mapped for reading; freed in
/// `Drop`. Importing takes the descriptor's ownership.
pub struct ImportedMemory {
    device: Arc<Device>,
    memory: vk::DeviceMemory,
    mapped: *const u8,
    size: usize,
}

impl ImportedMemory {
    /// Imports `fd` (of an allocation described by `info`) on `device`, which must be the
    /// exporting device or one with the same UUIDs, and maps its first `size` bytes.
    pub fn import(device: &Arc<Device>, fd: i32, info: ExportInfo, size: usize) -> Result<Self> {
        if !device.caps().external_memory_fd {
            return Err(unsupported(device));
        }
        let caps = device.caps();
        if caps.device_uuid != info.device_uuid || caps.driver_uuid != info.driver_uuid {
            return Err(GpuError::Unsupported(
                "the memory was exported by another device or driver".into(),
            ));
        }
        if size as u64 > info.allocation_size {
            return Err(GpuError::Limit(format!(
                "{size} bytes asked of an allocation of {}",
                info.allocation_size
            )));
        }
        let mut import = vk::ImportMemoryFdInfoKHR::default()
            .handle_type(HANDLE)
            .fd(fd);
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(info.allocation_size)
            .memory_type_index(info.memory_type_index)
            .push_next(&mut import);
        // SAFETY: valid device; on success the driver owns `fd`.
        let memory =
            unsafe { device.raw.allocate_memory(&alloc, None) }.vk("vkAllocateMemory (import)")?;
        // SAFETY: the imported memory is of the exporter's host-visible type.
        let mapped = unsafe {
            device
                .raw
                .map_memory(memory, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty())
        };
        match mapped.vk("vkMapMemory (import)") {
            Ok(p) => Ok(ImportedMemory {
                device: device.clone(),
                memory,
                mapped: p.cast::<u8>().cast_const(),
                size,
            }),
            Err(e) => {
                // SAFETY: nothing uses the memory.
                unsafe { device.raw.free_memory(memory, None) };
                Err(e)
            }
        }
    }

    pub fn bytes(&self) -> &[u8] {
        // SAFETY: the mapping covers at least `size` bytes and lives as long as `self`.
        unsafe { std::slice::from_raw_parts(self.mapped, self.size) }
    }
}

impl Drop for ImportedMemory {
    fn drop(&mut self) {
        // SAFETY: the mapping and memory belong to this value; nothing else uses them.
        unsafe {
            self.device.raw.unmap_memory(self.memory);
            self.device.raw.free_memory(self.memory, None);
        }
    }
}

const SEMAPHORE_HANDLE: vk::ExternalSemaphoreHandleTypeFlags =
    vk::ExternalSemaphoreHandleTypeFlags::OPAQUE_FD;

/// Destroys `raw` once the queue is idle, so that no pending signal or wait uses it.
fn destroy_when_idle(device: &Device, raw: vk::Semaphore) {
    let _ = device.wait_idle();
    // SAFETY: the queue is idle and `raw` belongs to the caller, which is being dropped.
    unsafe { device.raw.destroy_semaphore(raw, None) };
}

/// A binary semaphore exportable as an opaque file descriptor; freed in `Drop`.
pub struct ExportedSemaphore {
    device: Arc<Device>,
    raw: vk::Semaphore,
}

fn no_semaphore_export(device: &Device, why: &str) -> GpuError {
    GpuError::Unsupported(format!("{} {why}", device.caps().name))
}

impl ExportedSemaphore {
    /// A new binary semaphore, unsignalled; `Unsupported` where the device cannot export one.
    pub fn new(device: &Arc<Device>) -> Result<Self> {
        if !device.caps().external_semaphore_fd {
            return Err(no_semaphore_export(
                device,
                "offers no VK_KHR_external_semaphore_fd (binary, opaque descriptors)",
            ));
        }
        let mut export = vk::ExportSemaphoreCreateInfo::default().handle_types(SEMAPHORE_HANDLE);
        let info = vk::SemaphoreCreateInfo::default().push_next(&mut export);
        // SAFETY: valid device with the extension enabled; the chain lives across the call.
        let raw = unsafe { device.raw.create_semaphore(&info, None) }.vk("vkCreateSemaphore")?;
        Ok(ExportedSemaphore {
            device: device.clone(),
            raw,
        })
    }

    /// A new file descriptor of the semaphore; the caller owns it (an importer takes it over).
    pub fn export_fd(&self) -> Result<i32> {
        let ext = ash::khr::external_semaphore_fd::Device::new(
            &self.device.instance().raw,
            &self.device.raw,
        );
        let info = vk::SemaphoreGetFdInfoKHR::default()
            .semaphore(self.raw)
            .handle_type(SEMAPHORE_HANDLE);
        // SAFETY: the semaphore was created exportable as an opaque descriptor.
        unsafe { ext.get_semaphore_fd(&info) }.vk("vkGetSemaphoreFdKHR")
    }

    /// Signals the semaphore from the queue once: the host's writes before this call (the
    /// frame) are visible to whoever waits on it. One signal per frame, one wait per signal.
    pub fn signal(&self) -> Result<()> {
        let signal = [self.raw];
        let submit = vk::SubmitInfo::default().signal_semaphores(&signal);
        // SAFETY: the batch holds no command buffers, only the signal of a semaphore this value
        // owns.
        unsafe {
            self.device
                .submit(&submit, "vkQueueSubmit (frame semaphore)")
        }
    }
}

impl Drop for ExportedSemaphore {
    fn drop(&mut self) {
        // Importers hold their own reference to the payload.
        destroy_when_idle(&self.device, self.raw);
    }
}

/// A semaphore imported from a descriptor `ExportedSemaphore` gave, as another Vulkan device
/// of the host would hold it; freed in `Drop`. Importing takes the descriptor's ownership.
pub struct ImportedSemaphore {
    device: Arc<Device>,
    raw: vk::Semaphore,
}

impl ImportedSemaphore {
    pub fn import(device: &Arc<Device>, fd: i32) -> Result<Self> {
        if !device.caps().external_semaphore_fd {
            return Err(no_semaphore_export(
                device,
                "offers no VK_KHR_external_semaphore_fd (binary, opaque descriptors)",
            ));
        }
        // SAFETY: valid device; a plain binary semaphore.
        let raw = unsafe {
            device
                .raw
                .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
        }
        .vk("vkCreateSemaphore")?;
        let ext = ash::khr::external_semaphore_fd::Device::new(&device.instance().raw, &device.raw);
        let info = vk::ImportSemaphoreFdInfoKHR::default()
            .semaphore(raw)
            .handle_type(SEMAPHORE_HANDLE)
            .fd(fd);
        // SAFETY: `raw` was just created and nothing uses it; on success the driver owns `fd`.
        if let Err(e) = unsafe { ext.import_semaphore_fd(&info) }.vk("vkImportSemaphoreFdKHR") {
            // SAFETY: nothing uses the semaphore.
            unsafe { device.raw.destroy_semaphore(raw, None) };
            return Err(e);
        }
        Ok(ImportedSemaphore {
            device: device.clone(),
            raw,
        })
    }

    /// Waits, on this device's queue, for the exporter's next signal; returns once the queue has
    /// passed the wait (a reader then reads the frame).
    pub fn wait(&self) -> Result<()> {
        let waits = [self.raw];
        let stages = [vk::PipelineStageFlags::ALL_COMMANDS];
        let submit = vk::SubmitInfo::default()
            .wait_semaphores(&waits)
            .wait_dst_stage_mask(&stages);
        // SAFETY: the batch only waits on a semaphore this value owns, which the exporter
        // signals.
        unsafe {
            self.device
                .submit(&submit, "vkQueueSubmit (wait on the frame)")
        }?;
        self.device.wait_idle()
    }
}

impl Drop for ImportedSemaphore {
    fn drop(&mut self) {
        destroy_when_idle(&self.device, self.raw);
    }
}
