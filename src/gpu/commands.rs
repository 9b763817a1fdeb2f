use std::sync::Arc;

use ash::vk;

use super::buffer::Buffer;
use super::device::Device;
use super::error::{GpuError, VkContext};
use super::pipeline::{BindingKind, ComputePipeline};
use super::timeline::Timeline;
use super::timestamps::TimestampPool;
use super::Result;

/// A buffer bound to a dispatch: the whole of it, or `range` bytes from `offset`.
#[derive(Clone, Copy)]
pub struct Bound<'a> {
    pub buffer: &'a Buffer,
    pub offset: u64,
    pub range: Option<u64>,
}

impl<'a> From<&'a Buffer> for Bound<'a> {
    fn from(buffer: &'a Buffer) -> Self {
        Bound {
            buffer,
            offset: 0,
            range: None,
        }
    }
}

impl<'a> Bound<'a> {
    /// `range` bytes of `buffer` from `offset`.
    pub fn range(buffer: &'a Buffer, offset: u64, range: u64) -> Self {
        Bound {
            buffer,
            offset,
            range: Some(range),
        }
    }
}

/// A command pool with one primary command buffer, recorded, submitted with a timeline-semaphore
/// signal, and waited for. Recording methods return `&mut Self` so a pass reads as one chain.
pub struct Commands {
    device: Arc<Device>,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    recording: bool,
    /// Timeline value of the last submission of this buffer, waited for before re-recording.
    pending: Option<(vk::Semaphore, u64)>,
}

impl Commands {
    pub fn new(device: &Arc<Device>) -> Result<Self> {
        let info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(device.queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: valid device and queue family.
        let pool =
            unsafe { device.raw.create_command_pool(&info, None) }.vk("vkCreateCommandPool")?;
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: `pool` was just created.
        let cmd = match unsafe { device.raw.allocate_command_buffers(&alloc) } {
            Ok(v) => v[0],
            Err(e) => {
                // SAFETY: the pool has no buffers in use.
                unsafe { device.raw.destroy_command_pool(pool, None) };
                return Err(GpuError::Vk {
                    call: "vkAllocateCommandBuffers",
                    result: e,
                });
            }
        };
        Ok(Commands {
            device: device.clone(),
            pool,
            cmd,
            recording: false,
            pending: None,
        })
    }

    /// Waits until this buffer's last submission has finished (host memory it reads, such as
    /// staging, may then be rewritten).
    pub fn wait_pending(&mut self) -> Result<()> {
        if let Some((sem, value)) = self.pending.take() {
            let sems = [sem];
            let values = [value];
            let info = vk::SemaphoreWaitInfo::default()
                .semaphores(&sems)
                .values(&values);
            // SAFETY: the semaphore belongs to a Timeline that outlives its submissions.
            unsafe { self.device.raw.wait_semaphores(&info, 600_000_000_000) }
                .vk("vkWaitSemaphores")?;
        }
        Ok(())
    }

    pub(crate) fn device(&self) -> &Arc<Device> {
        &self.device
    }

    pub(crate) fn raw(&self) -> vk::CommandBuffer {
        self.cmd
    }

    /// Starts recording (waiting first for this buffer's previous submission).
    pub fn begin(&mut self) -> Result<&mut Self> {
        self.wait_pending()?;
        let info = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: the buffer is not in use (waited above) and was allocated from a resettable pool.
        unsafe {
            self.device
                .raw
                .reset_command_buffer(self.cmd, vk::CommandBufferResetFlags::empty())
                .vk("vkResetCommandBuffer")?;
            self.device
                .raw
                .begin_command_buffer(self.cmd, &info)
                .vk("vkBeginCommandBuffer")?;
        }
        self.recording = true;
        Ok(self)
    }

    /// Records a dispatch of `pipeline` over `groups` workgroups with the buffers at bindings
    /// 0..n and the push-constant bytes.
    pub fn dispatch(
        &mut self,
        pipeline: &ComputePipeline,
        buffers: &[&Buffer],
        push: &[u8],
        groups: [u32; 3],
    ) -> Result<&mut Self> {
        let bound: Vec<Bound> = buffers.iter().map(|&b| Bound::from(b)).collect();
        self.dispatch_bound(pipeline, &bound, push, groups)
    }

    /// As `dispatch`, where a storage binding may be a range of its buffer (a buffer larger
    /// than one binding holds, bound a part at a time).
    pub fn dispatch_bound(
        &mut self,
        pipeline: &ComputePipeline,
        buffers: &[Bound],
        push: &[u8],
        groups: [u32; 3],
    ) -> Result<&mut Self> {
        if buffers.len() != pipeline.bindings as usize {
            return Err(GpuError::Limit(format!(
                "{} takes {} buffers, got {}",
                pipeline.kernel().name(),
                pipeline.bindings,
                buffers.len()
            )));
        }
        if push.len() != pipeline.push_constant_bytes as usize {
            return Err(GpuError::Limit(format!(
                "{} takes {} push-constant bytes, got {}",
                pipeline.kernel().name(),
                pipeline.push_constant_bytes,
                push.len()
            )));
        }
        let max = self.device.caps().limits.max_compute_work_group_count;
        if groups.iter().zip(max.iter()).any(|(g, m)| g > m) {
            return Err(GpuError::Limit(format!(
                "{}: {groups:?} workgroups exceed the device's {max:?}",
                pipeline.kernel().name()
            )));
        }
        let caps = self.device.caps();
        let align = caps.limits.min_storage_buffer_offset_alignment;
        let max = caps.max_binding_bytes();
        for (i, (b, kind)) in buffers.iter().zip(&pipeline.kinds).enumerate() {
            let Some(range) = b.range else { continue };
            let fits = b
                .offset
                .checked_add(range)
                .is_some_and(|e| e <= b.buffer.size());
            if *kind != BindingKind::Storage
                || !fits
                || b.offset % align != 0
                || range == 0
                || range > max
            {
                return Err(GpuError::Limit(format!(
                    "{} binding {i}: bytes {}..+{range} of a {}-byte buffer (storage bindings \
                     only, offsets a multiple of {align}, at most {max} bytes)",
                    pipeline.kernel().name(),
                    b.offset,
                    b.buffer.size()
                )));
            }
        }
        let infos: Vec<_> = buffers
            .iter()
            .map(|b| {
                [vk::DescriptorBufferInfo {
                    buffer: b.buffer.raw,
                    offset: b.offset,
                    range: b.range.unwrap_or(vk::WHOLE_SIZE),
                }]
            })
            .collect();
        let views = buffers
            .iter()
            .zip(&pipeline.kinds)
            .map(|(b, kind)| match kind {
                BindingKind::Texel(format) => b.buffer.texel_view(*format).map(|v| [v]),
                _ => Ok([vk::BufferView::null()]),
            })
            .collect::<Result<Vec<_>>>()?;
        let writes: Vec<_> = infos
            .iter()
            .zip(&views)
            .zip(&pipeline.kinds)
            .enumerate()
            .map(|(i, ((info, view), kind))| {
                let write = vk::WriteDescriptorSet::default()
                    .dst_binding(i as u32)
                    .descriptor_type(kind.descriptor_type());
                match kind {
                    BindingKind::Texel(_) => write.texel_buffer_view(view),
                    _ => write.buffer_info(info),
                }
            })
            .collect();
        // SAFETY: recording; the pipeline, its layout and the buffers outlive the submission
        // (callers wait for it before dropping them).
        unsafe {
            let d = &self.device.raw;
            d.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, pipeline.raw);
            self.device.push_descriptor.cmd_push_descriptor_set(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.layout,
                0,
                &writes,
            );
            if !push.is_empty() {
                d.cmd_push_constants(
                    self.cmd,
                    pipeline.layout,
                    vk::ShaderStageFlags::COMPUTE,
                    0,
                    push,
                );
            }
            if groups.iter().all(|&g| g > 0) {
                d.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
            }
        }
        Ok(self)
    }

    /// Makes all earlier shader and transfer writes visible to later shader and transfer work.
    pub fn barrier(&mut self) -> &mut Self {
        let stages = vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::TRANSFER;
        let mb = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(
                vk::AccessFlags::SHADER_READ
                    | vk::AccessFlags::SHADER_WRITE
                    | vk::AccessFlags::TRANSFER_READ
                    | vk::AccessFlags::TRANSFER_WRITE,
            );
        // SAFETY: recording.
        unsafe {
            self.device.raw.cmd_pipeline_barrier(
                self.cmd,
                stages,
                stages,
                vk::DependencyFlags::empty(),
                &[mb],
                &[],
                &[],
            )
        };
        self
    }

    /// Fills `size` bytes of `buffer` from `offset` with the 32-bit `value`.
    pub fn fill(&mut self, buffer: &Buffer, offset: u64, size: u64, value: u32) -> &mut Self {
        // SAFETY: recording; callers keep the range inside the buffer (multiples of 4).
        unsafe {
            self.device
                .raw
                .cmd_fill_buffer(self.cmd, buffer.raw, offset, size, value)
        };
        self
    }

    /// Copies `size` bytes between buffers.
    pub fn copy(
        &mut self,
        src: &Buffer,
        src_offset: u64,
        dst: &Buffer,
        dst_offset: u64,
        size: u64,
    ) -> &mut Self {
        let region = vk::BufferCopy {
            src_offset,
            dst_offset,
            size,
        };
        // SAFETY: recording; callers keep ranges inside both buffers.
        unsafe {
            self.device
                .raw
                .cmd_copy_buffer(self.cmd, src.raw, dst.raw, &[region])
        };
        self
    }

    /// Resets the whole timestamp pool (record before the first `timestamp`).
    pub fn reset_timestamps(&mut self, pool: &TimestampPool) -> &mut Self {
        // SAFETY: recording; the pool outlives the submission.
        unsafe {
            self.device
                .raw
                .cmd_reset_query_pool(self.cmd, pool.raw, 0, pool.count)
        };
        self
    }

    /// Writes timestamp `index` once all earlier commands have completed.
    pub fn timestamp(&mut self, pool: &TimestampPool, index: u32) -> &mut Self {
        // SAFETY: recording; index < pool.count is the caller's contract, checked by validation.
        unsafe {
            self.device.raw.cmd_write_timestamp(
                self.cmd,
                vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                pool.raw,
                index,
            )
        };
        self
    }

    /// Ends recording and submits, waiting on `(timeline, value)` pairs and signalling the
    /// timeline's next value, which is returned. The host does not wait.
    pub fn submit(&mut self, waits: &[(&Timeline, u64)], signal: &mut Timeline) -> Result<u64> {
        if !self.recording {
            return Err(GpuError::Limit("submit without begin".into()));
        }
        // SAFETY: recording was begun on this buffer.
        unsafe { self.device.raw.end_command_buffer(self.cmd) }.vk("vkEndCommandBuffer")?;
        self.recording = false;
        let value = signal.next_value();
        let wait_sems: Vec<_> = waits.iter().map(|(t, _)| t.raw).collect();
        let wait_values: Vec<_> = waits.iter().map(|(_, v)| *v).collect();
        let wait_stages = vec![vk::PipelineStageFlags::ALL_COMMANDS; waits.len()];
        let signal_sems = [signal.raw];
        let signal_values = [value];
        let mut timeline_info = vk::TimelineSemaphoreSubmitInfo::default()
            .wait_semaphore_values(&wait_values)
            .signal_semaphore_values(&signal_values);
        let cmds = [self.cmd];
        let submit = vk::SubmitInfo::default()
            .wait_semaphores(&wait_sems)
            .wait_dst_stage_mask(&wait_stages)
            .command_buffers(&cmds)
            .signal_semaphores(&signal_sems)
            .push_next(&mut timeline_info);
        // SAFETY: the command buffer is fully recorded and every object it references outlives
        // the submission.
        unsafe { self.device.submit(&submit, "vkQueueSubmit") }?;
        self.pending = Some((signal.raw, value));
        Ok(value)
    }

    /// Submits and blocks until the work has finished.
    pub fn submit_and_wait(&mut self, timeline: &mut Timeline) -> Result<()> {
        let value = self.submit(&[], timeline)?;
        timeline.wait(value)?;
        self.pending = None;
        Ok(())
    }
}

impl Drop for Commands {
    fn drop(&mut self) {
        // SAFETY: the queue goes idle before the buffer is freed with its pool, so no submission
        // still uses it (the timeline it signalled may already be gone).
        unsafe {
            {
                let _q = self
                    .device
                    .queue_lock
                    .lock()
                    .unwrap_or_else(|p| p.into_inner());
                let _ = self.device.raw.queue_wait_idle(self.device.queue);
            }
            self.device.raw.free_command_buffers(self.pool, &[self.cmd]);
            self.device.raw.destroy_command_pool(self.pool, None);
        }
    }
}
