use ash::vk;
use serde::Serialize;

use super::device::Device;

/// One memory heap.
#[derive(Debug, Clone, Serialize)]
pub struct HeapReport {
    pub size_bytes: u64,
    pub device_local: bool,
}

/// What `lfsn info` reports about the chosen device.
#[derive(Debug, Clone, Serialize)]
pub struct DeviceReport {
    pub device: String,
    pub device_type: String,
    pub vendor_id: u32,
    pub device_id: u32,
    pub driver: String,
    pub driver_info: String,
    pub api_version: String,
    pub subgroup_size: u32,
    pub min_subgroup_size: u32,
    pub max_subgroup_size: u32,
    pub subgroup_operations: Vec<&'static str>,
    pub subgroup_in_compute: bool,
    pub subgroup_size_control: bool,
    pub shader_float16: bool,
    pub storage_buffer_16bit: bool,
    /// 64-bit integers in shaders, which the Winograd kernels need (without them every layer
    /// runs the direct convolution).
    pub shader_int64: bool,
    pub timeline_semaphores: bool,
    /// Frames can be handed to a host as exported memory (else the engine copies them into
    /// the host's buffer).
    pub external_memory_fd: bool,
    /// Semaphores could be exported beside them.
    pub external_semaphore_fd: bool,
    /// What the network kernels will compute in when f16 is missing: "f32".
    pub f16_fallback: Option<&'static str>,
    pub validation: bool,
    pub pipeline_cache_from_disk: bool,
    pub heaps: Vec<HeapReport>,
    pub max_storage_buffer_range: u32,
    pub max_compute_work_group_invocations: u32,
    pub max_compute_work_group_size: [u32; 3],
    pub max_compute_work_group_count: [u32; 3],
    pub max_compute_shared_memory_size: u32,
    pub max_push_constants_size: u32,
    pub timestamp_period_ns: f32,
}

impl DeviceReport {
    pub fn of(device: &Device) -> Self {
        let c = device.caps();
        let l = &c.limits;
        let heaps = c.memory.memory_heaps[..c.memory.memory_heap_count as usize]
            .iter()
            .map(|h| HeapReport {
                size_bytes: h.size,
                device_local: h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL),
            })
            .collect();
        let v = c.api_version;
        DeviceReport {
            device: c.name.clone(),
            device_type: format!("{:?}", c.device_type).to_lowercase(),
            vendor_id: c.vendor_id,
            device_id: c.device_id,
            driver: c.driver_name.clone(),
            driver_info: c.driver_info.clone(),
            api_version: format!(
                "{}.{}.{}",
                vk::api_version_major(v),
                vk::api_version_minor(v),
                vk::api_version_patch(v)
            ),
            subgroup_size: c.subgroup_size,
            min_subgroup_size: c.min_subgroup_size,
            max_subgroup_size: c.max_subgroup_size,
            subgroup_operations: c.subgroup_operation_names(),
            subgroup_in_compute: c.subgroup_in_compute,
            subgroup_size_control: c.subgroup_size_control,
            shader_float16: c.shader_float16,
            storage_buffer_16bit: c.storage_buffer_16bit,
            shader_int64: c.shader_int64,
            timeline_semaphores: c.timeline_semaphores,
            external_memory_fd: c.external_memory_fd,
            external_semaphore_fd: c.external_semaphore_fd,
            f16_fallback: (!c.shader_float16 || !c.storage_buffer_16bit).then_some("f32"),
            validation: device.instance().validating(),
            pipeline_cache_from_disk: device.pipeline_cache.loaded_from_disk,
            heaps,
            max_storage_buffer_range: l.max_storage_buffer_range,
            max_compute_work_group_invocations: l.max_compute_work_group_invocations,
            max_compute_work_group_size: l.max_compute_work_group_size,
            max_compute_work_group_count: l.max_compute_work_group_count,
            max_compute_shared_memory_size: l.max_compute_shared_memory_size,
            max_push_constants_size: l.max_push_constants_size,
            timestamp_period_ns: l.timestamp_period,
        }
    }
}
