use std::sync::Arc;

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::buffer::Buffer;
use super::device::Device;
use super::error::{GpuError, VkContext};
use super::Result;

/// A 2D or 3D image with one mip level, its view and its allocation. Between commands it is in
/// GENERAL layout (for kernels); copies move it to the transfer layouts and back.
pub struct Image {
    device: Arc<Device>,
    pub(crate) raw: vk::Image,
    pub(crate) view: vk::ImageView,
    allocation: Option<Allocation>,
    pub extent: [u32; 3],
    pub format: vk::Format,
    layout: vk::ImageLayout,
}

impl Image {
    /// An image of `extent` (depth 1 makes it 2D) and `format`.
    pub fn new(
        device: &Arc<Device>,
        name: &str,
        extent: [u32; 3],
        format: vk::Format,
    ) -> Result<Self> {
        let limits = &device.caps().limits;
        let (ty, view_ty, max) = if extent[2] > 1 {
            (
                vk::ImageType::TYPE_3D,
                vk::ImageViewType::TYPE_3D,
                limits.max_image_dimension3_d,
            )
        } else {
            (
                vk::ImageType::TYPE_2D,
                vk::ImageViewType::TYPE_2D,
                limits.max_image_dimension2_d,
            )
        };
        if extent.iter().any(|&e| e == 0 || e > max) {
            return Err(GpuError::Limit(format!(
                "{name}: image extent {extent:?} exceeds the device's {max} per side"
            )));
        }
        let info = vk::ImageCreateInfo::default()
            .image_type(ty)
            .format(format)
            .extent(vk::Extent3D {
                width: extent[0],
                height: extent[1],
                depth: extent[2],
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(
                vk::ImageUsageFlags::STORAGE
                    | vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_SRC
                    | vk::ImageUsageFlags::TRANSFER_DST,
            )
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.raw.create_image(&info, None) }.vk("vkCreateImage")?;
        let mut image = Image {
            device: device.clone(),
            raw,
            view: vk::ImageView::null(),
            allocation: None,
            extent,
            format,
            layout: vk::ImageLayout::UNDEFINED,
        };
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { device.raw.get_image_memory_requirements(raw) };
        let allocation = device
            .allocator()
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| GpuError::Memory(format!("{name}: {e}")))?;
        // SAFETY: the allocation satisfies the image's requirements and is bound once.
        unsafe {
            device
                .raw
                .bind_image_memory(raw, allocation.memory(), allocation.offset())
        }
        .vk("vkBindImageMemory")?;
        image.allocation = Some(allocation);
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(view_ty)
            .format(format)
            .subresource_range(Self::range());
        // SAFETY: the image is bound to memory.
        image.view =
            unsafe { device.raw.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
        Ok(image)
    }

    pub(crate) fn range() -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange {
            aspect_mask: vk::ImageAspectFlags::COLOR,
            base_mip_level: 0,
            level_count: 1,
            base_array_layer: 0,
            layer_count: 1,
        }
    }

    /// The barrier that moves the image to `layout` (contents are kept, except from UNDEFINED).
    pub(crate) fn transition(
        &mut self,
        layout: vk::ImageLayout,
    ) -> vk::ImageMemoryBarrier<'static> {
        let all = vk::AccessFlags::TRANSFER_READ
            | vk::AccessFlags::TRANSFER_WRITE
            | vk::AccessFlags::SHADER_READ
            | vk::AccessFlags::SHADER_WRITE;
        let barrier = vk::ImageMemoryBarrier::default()
            .src_access_mask(if self.layout == vk::ImageLayout::UNDEFINED {
                vk::AccessFlags::empty()
            } else {
                all
            })
            .dst_access_mask(all)
            .old_layout(self.layout)
            .new_layout(layout)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(self.raw)
            .subresource_range(Self::range());
        self.layout = layout;
        barrier
    }

    /// Buffer-to-image (or back) copy region of the whole image.
    pub(crate) fn whole(&self) -> vk::BufferImageCopy {
        vk::BufferImageCopy {
            buffer_offset: 0,
            buffer_row_length: 0,
            buffer_image_height: 0,
            image_subresource: vk::ImageSubresourceLayers {
                aspect_mask: vk::ImageAspectFlags::COLOR,
                mip_level: 0,
                base_array_layer: 0,
                layer_count: 1,
            },
            image_offset: vk::Offset3D::default(),
            image_extent: vk::Extent3D {
                width: self.extent[0],
                height: self.extent[1],
                depth: self.extent[2],
            },
        }
    }

    /// Bytes a tightly packed copy of the whole image takes.
    pub fn bytes(&self, texel_bytes: u64) -> u64 {
        self.extent.iter().map(|&e| u64::from(e)).product::<u64>() * texel_bytes
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        // SAFETY: owners wait for submitted work before dropping images; view before image,
        // then the memory.
        unsafe {
            if self.view != vk::ImageView::null() {
                self.device.raw.destroy_image_view(self.view, None);
            }
            self.device.raw.destroy_image(self.raw, None);
        }
        if let Some(a) = self.allocation.take() {
            let _ = self.device.allocator().free(a);
        }
    }
}

/// Image copies, recorded with the layout transitions around them.
impl super::Commands {
    /// Copies a tightly packed buffer into the whole image.
    pub fn copy_to_image(&mut self, src: &Buffer, image: &mut Image) -> &mut Self {
        let region = image.whole();
        self.image_barrier(image.transition(vk::ImageLayout::TRANSFER_DST_OPTIMAL));
        // SAFETY: recording; the image is in TRANSFER_DST_OPTIMAL for the copy.
        unsafe {
            self.device().raw.cmd_copy_buffer_to_image(
                self.raw(),
                src.raw,
                image.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            )
        };
        self.image_barrier(image.transition(vk::ImageLayout::GENERAL));
        self
    }

    /// Copies the whole image into a buffer.
    pub fn copy_from_image(&mut self, image: &mut Image, dst: &Buffer) -> &mut Self {
        let region = image.whole();
        self.image_barrier(image.transition(vk::ImageLayout::TRANSFER_SRC_OPTIMAL));
        // SAFETY: recording; the image is in TRANSFER_SRC_OPTIMAL for the copy.
        unsafe {
            self.device().raw.cmd_copy_image_to_buffer(
                self.raw(),
                image.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                dst.raw,
                &[region],
            )
        };
        self.image_barrier(image.transition(vk::ImageLayout::GENERAL));
        self
    }

    fn image_barrier(&mut self, barrier: vk::ImageMemoryBarrier<'static>) {
        let stages = vk::PipelineStageFlags::TRANSFER | vk::PipelineStageFlags::COMPUTE_SHADER;
        // SAFETY: recording; the barrier names a live image in its tracked layout.
        unsafe {
            self.device().raw.cmd_pipeline_barrier(
                self.raw(),
                stages,
                stages,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[barrier],
            )
        };
    }
}
