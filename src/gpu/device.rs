use std::ffi::CStr;
use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::error::{GpuError, VkContext};
use super::instance::Instance;
use super::pipeline_cache::PipelineCache;
use super::Result;
use crate::settings::{Settings, TuningOverrides};

/// What the chosen device offers and what was enabled on it.
#[derive(Debug, Clone)]
pub struct Capabilities {
    pub name: String,
    pub device_type: vk::PhysicalDeviceType,
    pub vendor_id: u32,
    pub device_id: u32,
    pub driver_name: String,
    pub driver_info: String,
    pub driver_version: u32,
    pub api_version: u32,
    pub pipeline_cache_uuid: [u8; 16],
    pub subgroup_size: u32,
    pub min_subgroup_size: u32,
    pub max_subgroup_size: u32,
    pub subgroup_operations: vk::SubgroupFeatureFlags,
    pub subgroup_in_compute: bool,
    /// Granted features (enabled on the logical device).
    pub shader_float16: bool,
    /// 64-bit integers in shaders: the Winograd kernels store 8 floats a lane as a u64vec4
    /// (on lavapipe a store is a loop over the lanes, so wider stores cost less per byte).
    pub shader_int64: bool,
    pub storage_buffer_16bit: bool,
    pub subgroup_size_control: bool,
    pub timeline_semaphores: bool,
    /// VK_KHR_external_memory_fd is enabled: memory can be exported as a file descriptor.
    pub external_memory_fd: bool,
    /// VK_KHR_external_semaphore_fd is enabled and binary semaphores export as opaque
    /// descriptors.
    pub external_semaphore_fd: bool,
    /// The device's and driver's UUIDs, which an importer of exported memory must match.
    pub device_uuid: [u8; 16],
    pub driver_uuid: [u8; 16],
    pub limits: vk::PhysicalDeviceLimits,
    pub memory: vk::PhysicalDeviceMemoryProperties,
    pub quirks: Quirks,
}

/// What a driver does that the kernels' tuning has to know, set from the driver (CPU drivers
/// such as lavapipe run an invocation's lanes on one core's SIMD unit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Quirks {
    /// A workgroup runs on one core: small ones (8 x 4 blocks) keep both cores busy on small
    /// layers, where a GPU wants 16 x 8.
    pub small_workgroups: bool,
    /// A storage store is a loop over the lanes whose cost is per lane and component, so a lane
    /// that stores 8 floats at once (two channels) pays.
    pub stores_loop_over_lanes: bool,
    /// F(6x6) Winograd's larger transforms cost more than its GEMM saves.
    pub winograd_f4_only: bool,
}

impl Quirks {
    fn of(device_type: vk::PhysicalDeviceType) -> Self {
        let cpu = device_type == vk::PhysicalDeviceType::CPU;
        Quirks {
            small_workgroups: cpu,
            stores_loop_over_lanes: cpu,
            winograd_f4_only: cpu,
        }
    }
}

impl Capabilities {
    /// The subgroup operations as the names Vulkan gives them.
    pub fn subgroup_operation_names(&self) -> Vec<&'static str> {
        let table = [
            (vk::SubgroupFeatureFlags::BASIC, "basic"),
            (vk::SubgroupFeatureFlags::VOTE, "vote"),
            (vk::SubgroupFeatureFlags::ARITHMETIC, "arithmetic"),
            (vk::SubgroupFeatureFlags::BALLOT, "ballot"),
            (vk::SubgroupFeatureFlags::SHUFFLE, "shuffle"),
            (
                vk::SubgroupFeatureFlags::SHUFFLE_RELATIVE,
                "shuffle_relative",
            ),
            (vk::SubgroupFeatureFlags::CLUSTERED, "clustered"),
            (vk::SubgroupFeatureFlags::QUAD, "quad"),
        ];
        table
            .iter()
            .filter(|(f, _)| self.subgroup_operations.contains(*f))
            .map(|(_, n)| *n)
            .collect()
    }

    /// A storage binding must not exceed this many bytes.
    pub fn max_binding_bytes(&self) -> u64 {
        u64::from(self.limits.max_storage_buffer_range)
    }

    /// The ranges, as (first part, count), in which `parts` parts of `part_bytes` each, back to
    /// back in one buffer, are bound a dispatch at a time: as many parts a range as one storage
    /// binding holds, rounded down so that every range starts at an offset the device accepts.
    /// None where not even one aligned step of parts fits a binding.
    pub fn binding_parts(&self, part_bytes: u64, parts: u64) -> Option<Vec<(u64, u64)>> {
        self.binding_parts_within(self.max_binding_bytes(), part_bytes, parts)
    }

    /// As `binding_parts`, for bindings of at most `max_binding` bytes (no more than the
    /// device's).
    pub fn binding_parts_within(
        &self,
        max_binding: u64,
        part_bytes: u64,
        parts: u64,
    ) -> Option<Vec<(u64, u64)>> {
        let step = parts_per_binding(
            max_binding.min(self.max_binding_bytes()),
            self.limits.min_storage_buffer_offset_alignment,
            part_bytes,
        )?;
        Some(
            (0..parts)
                .step_by(step as usize)
                .map(|first| (first, step.min(parts - first)))
                .collect(),
        )
    }
}

/// How many parts of `part_bytes` one range of `Capabilities::binding_parts` takes, for a
/// binding of `max_binding` bytes whose offsets must be multiples of `align`.
fn parts_per_binding(max_binding: u64, align: u64, part_bytes: u64) -> Option<u64> {
    let (align, part) = (align.max(1), part_bytes.max(1));
    let step = align / gcd(part, align);
    let fit = max_binding / part / step * step;
    (fit > 0).then_some(fit)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// How to pick among several devices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DevicePreference {
    /// Discrete GPU, then integrated, then virtual, then CPU drivers such as lavapipe.
    Best,
    /// Index in the driver's enumeration order, or a case-insensitive part of the name.
    Named(String),
}

fn type_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 0,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 3,
        _ => 4,
    }
}

struct Candidate {
    index: usize,
    physical: vk::PhysicalDevice,
    name: String,
    device_type: vk::PhysicalDeviceType,
    queue_family: Option<u32>,
    usable: std::result::Result<(), String>,
}

/// A logical device with one compute queue, the memory allocator and the pipeline cache.
pub struct Device {
    pub(crate) instance: Arc<Instance>,
    pub(crate) raw: ash::Device,
    pub(crate) push_descriptor: ash::khr::push_descriptor::Device,
    pub(crate) queue: vk::Queue,
    pub(crate) queue_family: u32,
    allocator: Mutex<ManuallyDrop<Allocator>>,
    pub(crate) pipeline_cache: PipelineCache,
    caps: Capabilities,
    tuning: TuningOverrides,
    // Serialises queue submission (VkQueue is externally synchronised).
    pub(crate) queue_lock: Mutex<()>,
}

fn cstr_field(bytes: &[std::ffi::c_char]) -> String {
    // SAFETY: Vulkan fills these fixed arrays with NUL-terminated strings.
    unsafe { CStr::from_ptr(bytes.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

impl Device {
    /// Submits one batch under the queue's lock (VkQueue is externally synchronised).
    ///
    /// # Safety
    /// Every object the batch references outlives its execution.
    pub(crate) unsafe fn submit(&self, submit: &vk::SubmitInfo, what: &'static str) -> Result<()> {
        let _q = self.queue_lock.lock().unwrap_or_else(|p| p.into_inner());
        // SAFETY: the queue is locked; the caller keeps the batch's objects alive.
        unsafe {
            self.raw
                .queue_submit(self.queue, std::slice::from_ref(submit), vk::Fence::null())
        }
        .vk(what)
    }

    /// Chooses the device `settings` names (or the best one) and creates it with the features
    /// lfsn uses, its pipeline cache and tuning from `settings`.
    pub fn new(instance: Arc<Instance>, settings: &Settings) -> Result<Arc<Self>> {
        let preference = &settings.device_preference();
        let candidates = Self::candidates(&instance)?;
        let pick = match preference {
            DevicePreference::Best => candidates
                .iter()
                .filter(|c| c.usable.is_ok())
                .min_by_key(|c| (type_rank(c.device_type), c.index)),
            DevicePreference::Named(want) => {
                let lower = want.to_lowercase();
                let found = candidates.iter().find(|c| {
                    want.parse::<usize>() == Ok(c.index) || c.name.to_lowercase().contains(&lower)
                });
                match found {
                    Some(c) => {
                        if let Err(why) = &c.usable {
                            return Err(GpuError::NoDevice(format!(
                                ": LFSN_DEVICE={want:?} names {} but {why}",
                                c.name
                            )));
                        }
                        Some(c)
                    }
                    None => {
                        let list = candidates
                            .iter()
                            .map(|c| format!("{}: {}", c.index, c.name))
                            .collect::<Vec<_>>()
                            .join(", ");
                        return Err(GpuError::DeviceNotFound(want.clone(), list));
                    }
                }
            }
        };
        let Some(pick) = pick else {
            let why = candidates
                .iter()
                .map(|c| {
                    format!(
                        "{}: {}",
                        c.name,
                        c.usable.as_ref().err().cloned().unwrap_or_default()
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            return Err(GpuError::NoDevice(if why.is_empty() {
                " found".into()
            } else {
                format!(" is usable ({why})")
            }));
        };
        Self::create(
            instance,
            pick.physical,
            pick.queue_family.unwrap(),
            settings,
        )
    }

    fn candidates(instance: &Instance) -> Result<Vec<Candidate>> {
        let raw = &instance.raw;
        // SAFETY: valid instance; plain queries.
        let physicals =
            unsafe { raw.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
        let mut out = Vec::new();
        for (index, &physical) in physicals.iter().enumerate() {
            // SAFETY: `physical` comes from this instance.
            let (props, families, exts) = unsafe {
                (
                    raw.get_physical_device_properties(physical),
                    raw.get_physical_device_queue_family_properties(physical),
                    raw.enumerate_device_extension_properties(physical)
                        .vk("vkEnumerateDeviceExtensionProperties")?,
                )
            };
            let queue_family = families
                .iter()
                .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
                .map(|i| i as u32);
            let has_push = exts.iter().any(|e| {
                e.extension_name_as_c_str()
                    .is_ok_and(|n| n == ash::khr::push_descriptor::NAME)
            });
            // SAFETY: `physical` comes from this instance.
            let texel_format_missing = super::pipeline::TexelFormat::ALL.into_iter().find(|f| {
                !unsafe { raw.get_physical_device_format_properties(physical, f.vk()) }
                    .buffer_features
                    .contains(vk::FormatFeatureFlags::UNIFORM_TEXEL_BUFFER)
            });
            let usable = if vk::api_version_minor(props.api_version) < 2
                && vk::api_version_major(props.api_version) == 1
            {
                Err("it offers Vulkan below 1.2".to_string())
            } else if queue_family.is_none() {
                Err("it has no compute queue".to_string())
            } else if !has_push {
                Err("it lacks VK_KHR_push_descriptor".to_string())
            } else if let Some(f) = texel_format_missing {
                Err(format!("it cannot read {:?} uniform texel buffers", f.vk()))
            } else {
                Ok(())
            };
            out.push(Candidate {
                index,
                physical,
                name: cstr_field(&props.device_name),
                device_type: props.device_type,
                queue_family,
                usable,
            });
        }
        Ok(out)
    }

    fn create(
        instance: Arc<Instance>,
        physical: vk::PhysicalDevice,
        queue_family: u32,
        settings: &Settings,
    ) -> Result<Arc<Self>> {
        let raw_instance = &instance.raw;
        let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut size_control = vk::PhysicalDeviceSubgroupSizeControlProperties::default();
        let mut ids = vk::PhysicalDeviceIDProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default()
            .push_next(&mut subgroup)
            .push_next(&mut driver)
            .push_next(&mut size_control)
            .push_next(&mut ids);
        let mut have11 = vk::PhysicalDeviceVulkan11Features::default();
        let mut have12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut have_sc = vk::PhysicalDeviceSubgroupSizeControlFeatures::default();
        let mut feats2 = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut have11)
            .push_next(&mut have12)
            .push_next(&mut have_sc);
        // SAFETY: the structure chains are well formed and live across the calls.
        let (memory, exts) = unsafe {
            raw_instance.get_physical_device_properties2(physical, &mut props2);
            raw_instance.get_physical_device_features2(physical, &mut feats2);
            (
                raw_instance.get_physical_device_memory_properties(physical),
                raw_instance
                    .enumerate_device_extension_properties(physical)
                    .vk("vkEnumerateDeviceExtensionProperties")?,
            )
        };
        let props = props2.properties;
        let shader_int64 = feats2.features.shader_int64 == vk::TRUE;
        let has_ext = |name: &CStr| {
            exts.iter()
                .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == name))
        };
        if have12.timeline_semaphore == vk::FALSE {
            return Err(GpuError::NoDevice(
                ": the device lacks timeline semaphores".into(),
            ));
        }
        let size_control_ext = has_ext(ash::ext::subgroup_size_control::NAME);
        let subgroup_size_control = have_sc.subgroup_size_control == vk::TRUE && size_control_ext;

        let mut want11 = vk::PhysicalDeviceVulkan11Features::default()
            .storage_buffer16_bit_access(have11.storage_buffer16_bit_access == vk::TRUE)
            .uniform_and_storage_buffer16_bit_access(
                have11.uniform_and_storage_buffer16_bit_access == vk::TRUE,
            );
        let mut want12 = vk::PhysicalDeviceVulkan12Features::default()
            .shader_float16(have12.shader_float16 == vk::TRUE)
            .timeline_semaphore(true)
            .host_query_reset(have12.host_query_reset == vk::TRUE);
        let mut want_sc = vk::PhysicalDeviceSubgroupSizeControlFeatures::default()
            .subgroup_size_control(subgroup_size_control)
            .compute_full_subgroups(
                subgroup_size_control && have_sc.compute_full_subgroups == vk::TRUE,
            );
        let mut ext_names = vec![ash::khr::push_descriptor::NAME.as_ptr()];
        if subgroup_size_control {
            ext_names.push(ash::ext::subgroup_size_control::NAME.as_ptr());
        }
        let external_memory_fd = has_ext(ash::khr::external_memory_fd::NAME);
        if external_memory_fd {
            ext_names.push(ash::khr::external_memory_fd::NAME.as_ptr());
        }
        // Offered, and able to export binary semaphores as opaque descriptors.
        let external_semaphore_fd = has_ext(ash::khr::external_semaphore_fd::NAME) && {
            let info = vk::PhysicalDeviceExternalSemaphoreInfo::default()
                .handle_type(vk::ExternalSemaphoreHandleTypeFlags::OPAQUE_FD);
            let mut p = vk::ExternalSemaphoreProperties::default();
            // SAFETY: `physical` comes from this instance; a plain query.
            unsafe {
                raw_instance
                    .get_physical_device_external_semaphore_properties(physical, &info, &mut p)
            };
            p.external_semaphore_features
                .contains(vk::ExternalSemaphoreFeatureFlags::EXPORTABLE)
        };
        if external_semaphore_fd {
            ext_names.push(ash::khr::external_semaphore_fd::NAME.as_ptr());
        }
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let want10 = vk::PhysicalDeviceFeatures::default().shader_int64(shader_int64);
        let mut info = vk::DeviceCreateInfo::default()
            .enabled_features(&want10)
            .queue_create_infos(&queues)
            .enabled_extension_names(&ext_names)
            .push_next(&mut want11)
            .push_next(&mut want12);
        if subgroup_size_control {
            info = info.push_next(&mut want_sc);
        }
        // SAFETY: `info` and everything it points to outlive the call.
        let raw =
            unsafe { raw_instance.create_device(physical, &info, None) }.vk("vkCreateDevice")?;
        // SAFETY: the family and index were requested above.
        let queue = unsafe { raw.get_device_queue(queue_family, 0) };
        let push_descriptor = ash::khr::push_descriptor::Device::new(raw_instance, &raw);

        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: raw_instance.clone(),
            device: raw.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: nothing was created on the device yet.
                unsafe { raw.destroy_device(None) };
                return Err(GpuError::Memory(e.to_string()));
            }
        };

        let caps = Capabilities {
            name: cstr_field(&props.device_name),
            device_type: props.device_type,
            vendor_id: props.vendor_id,
            device_id: props.device_id,
            driver_name: cstr_field(&driver.driver_name),
            driver_info: cstr_field(&driver.driver_info),
            driver_version: props.driver_version,
            api_version: props.api_version,
            pipeline_cache_uuid: props.pipeline_cache_uuid,
            subgroup_size: subgroup.subgroup_size,
            min_subgroup_size: size_control.min_subgroup_size.max(1),
            max_subgroup_size: size_control.max_subgroup_size.max(subgroup.subgroup_size),
            subgroup_operations: subgroup.supported_operations,
            subgroup_in_compute: subgroup
                .supported_stages
                .contains(vk::ShaderStageFlags::COMPUTE),
            shader_float16: have12.shader_float16 == vk::TRUE,
            shader_int64,
            storage_buffer_16bit: have11.storage_buffer16_bit_access == vk::TRUE,
            subgroup_size_control,
            timeline_semaphores: true,
            external_memory_fd,
            external_semaphore_fd,
            device_uuid: ids.device_uuid,
            driver_uuid: ids.driver_uuid,
            limits: props.limits,
            memory,
            quirks: Quirks::of(props.device_type),
        };
        let pipeline_cache = PipelineCache::open(&raw, &caps, settings.pipeline_cache.as_deref());
        let pipeline_cache = match pipeline_cache {
            Ok(c) => c,
            Err(e) => {
                drop(allocator);
                // SAFETY: nothing else was created on the device.
                unsafe { raw.destroy_device(None) };
                return Err(e);
            }
        };
        Ok(Arc::new(Device {
            instance,
            raw,
            push_descriptor,
            queue,
            queue_family,
            allocator: Mutex::new(ManuallyDrop::new(allocator)),
            pipeline_cache,
            caps,
            tuning: settings.tuning,
            queue_lock: Mutex::new(()),
        }))
    }

    /// The tuning the device was opened with (the networks apply it over their defaults).
    pub fn tuning_overrides(&self) -> &TuningOverrides {
        &self.tuning
    }

    /// What the device offers and what was enabled.
    pub fn caps(&self) -> &Capabilities {
        &self.caps
    }

    /// The instance this device was made from.
    pub fn instance(&self) -> &Arc<Instance> {
        &self.instance
    }

    /// Bytes of device memory held by live allocations now.
    pub fn allocated_bytes(&self) -> u64 {
        self.allocator().generate_report().total_allocated_bytes
    }

    pub(crate) fn allocator(&self) -> MutexGuard<'_, ManuallyDrop<Allocator>> {
        self.allocator.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Waits until the queue has finished all submitted work.
    pub fn wait_idle(&self) -> Result<()> {
        let _q = self.queue_lock.lock().unwrap_or_else(|p| p.into_inner());
        // SAFETY: the queue lock is held, so no submission races this wait.
        unsafe { self.raw.device_wait_idle() }.vk("vkDeviceWaitIdle")
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: all resources hold an Arc to this device, so none is alive; the device is idle
        // after the wait. The allocator goes before the device it allocates from.
        unsafe {
            let _ = self.raw.device_wait_idle();
            self.pipeline_cache.save_and_destroy(&self.raw);
            ManuallyDrop::drop(self.allocator.get_mut().unwrap_or_else(|p| p.into_inner()));
            self.raw.destroy_device(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::parts_per_binding;

    #[test]
    fn parts_per_binding_keep_offsets_aligned() {
        let mib = 1 << 20;
        // lavapipe: 128 MiB, offsets of 16 bytes; RGBA f32 views are multiples of 16, so every
        // part that fits is taken.
        let part = 45 * 29 * 16;
        assert_eq!(
            parts_per_binding(128 * mib, 16, part),
            Some(128 * mib / part)
        );
        // Offsets of 64 bytes and parts of 16 x an odd count: every fourth part starts a range.
        let n = parts_per_binding(128 * mib, 64, part).unwrap();
        assert_eq!(n % 4, 0);
        assert!(n * part <= 128 * mib && (n + 4) * part > 128 * mib);
        // A part larger than the binding, or too large for an aligned step: none.
        assert_eq!(parts_per_binding(128 * mib, 16, 129 * mib), None);
        assert_eq!(parts_per_binding(128 * mib, 256, 100 * mib + 16), None);
    }
}
