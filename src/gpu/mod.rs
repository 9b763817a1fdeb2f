//! The Vulkan layer: raw Vulkan through `ash`, memory through `gpu-allocator`.
//!
//! Ownership: [`Instance`] owns the loader, the instance and the debug messenger; [`Device`] owns the
//! logical device, its queue, the allocator and the pipeline cache, and keeps its instance alive.
//! Every resource ([`Buffer`], [`Kernel pipelines`](ComputePipeline), [`Timeline`],
//! [`TimestampPool`], [`Commands`]) holds an `Arc<Device>` and frees itself in `Drop`, so handles
//! always go before the device that made them.

mod buffer;
mod commands;
mod device;
mod error;
mod external;
mod image;
mod info;
mod instance;
mod pipeline;
mod pipeline_cache;
mod staging;
mod timeline;
mod timestamps;

pub(crate) use buffer::grown;
pub use buffer::{read_buffer, upload_buffer, write_buffer, Buffer, BufferUsage};
pub use commands::{Bound, Commands};
pub use device::{Capabilities, Device, DevicePreference, Quirks};
pub use error::GpuError;
pub use external::{
    ExportInfo, ExportedMemory, ExportedSemaphore, ImportedMemory, ImportedSemaphore,
};
pub use image::Image;
pub use info::{DeviceReport, HeapReport};
pub use instance::{Instance, Validation};
pub use pipeline::{ComputePipeline, PipelineDesc, SpecValue, TexelFormat};
pub(crate) use staging::stage;
pub use timeline::Timeline;
pub use timestamps::TimestampPool;

/// Result type of the Vulkan layer.
pub type Result<T> = std::result::Result<T, GpuError>;
