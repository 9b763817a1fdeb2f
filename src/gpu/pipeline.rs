use std::sync::Arc;

use ash::vk;

use super::device::Device;
use super::error::{GpuError, VkContext};
use super::Result;
use crate::kernels::{Descriptor, Kernel};

/// A specialization constant's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpecValue {
    U32(u32),
    F32(f32),
    Bool(bool),
}

impl SpecValue {
    fn bytes(self) -> [u8; 4] {
        match self {
            SpecValue::U32(v) => v.to_le_bytes(),
            SpecValue::F32(v) => v.to_le_bytes(),
            SpecValue::Bool(v) => u32::from(v).to_le_bytes(),
        }
    }
}

/// The format a kernel reads a buffer in through a uniform texel buffer (`samplerBuffer` in
/// GLSL). On lavapipe a texel fetch is one vector gather while a storage-buffer load is a loop
/// over the lanes, about 6x slower: hot loops read their inputs this way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TexelFormat {
    R32F,
    R16F,
    Rgba32F,
    Rgba16F,
    /// `usamplerBuffer`: raw words (volume voxel pairs).
    R32Ui,
    /// `usamplerBuffer`: 4 raw words (f16-packed transfer-function entries).
    Rgba32Ui,
}

impl TexelFormat {
    pub const ALL: [TexelFormat; 6] = [
        Self::R32F,
        Self::R16F,
        Self::Rgba32F,
        Self::Rgba16F,
        Self::R32Ui,
        Self::Rgba32Ui,
    ];

    pub(crate) fn vk(self) -> vk::Format {
        match self {
            Self::R32F => vk::Format::R32_SFLOAT,
            Self::R16F => vk::Format::R16_SFLOAT,
            Self::Rgba32F => vk::Format::R32G32B32A32_SFLOAT,
            Self::Rgba16F => vk::Format::R16G16B16A16_SFLOAT,
            Self::R32Ui => vk::Format::R32_UINT,
            Self::Rgba32Ui => vk::Format::R32G32B32A32_UINT,
        }
    }

    /// Bytes per texel.
    pub fn bytes(self) -> u64 {
        match self {
            Self::R32F => 4,
            Self::R16F => 2,
            Self::Rgba32F => 16,
            Self::Rgba16F => 8,
            Self::R32Ui => 4,
            Self::Rgba32Ui => 16,
        }
    }
}

/// How to build a compute pipeline from a kernel.
#[derive(Debug, Clone)]
pub struct PipelineDesc {
    pub kernel: Kernel,
    /// Buffers at bindings 0..bindings: storage buffers unless listed in `texels`.
    pub bindings: u32,
    /// Bindings read as uniform texel buffers, with their formats.
    pub texels: Vec<(u32, TexelFormat)>,
    /// (constant_id, value)
    pub spec: Vec<(u32, SpecValue)>,
}

/// How a kernel reads the buffer at one binding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum BindingKind {
    Storage,
    /// A uniform block: small parameters that every invocation reads (on lavapipe a uniform
    /// load is one scalar load, a storage-buffer load a loop over the lanes).
    Uniform,
    Texel(TexelFormat),
}

impl BindingKind {
    pub(crate) fn descriptor_type(self) -> vk::DescriptorType {
        match self {
            BindingKind::Storage => vk::DescriptorType::STORAGE_BUFFER,
            BindingKind::Uniform => vk::DescriptorType::UNIFORM_BUFFER,
            BindingKind::Texel(_) => vk::DescriptorType::UNIFORM_TEXEL_BUFFER,
        }
    }
}

/// A compute pipeline with its push-descriptor set layout and pipeline layout.
pub struct ComputePipeline {
    device: Arc<Device>,
    pub(crate) raw: vk::Pipeline,
    pub(crate) layout: vk::PipelineLayout,
    set_layout: vk::DescriptorSetLayout,
    pub(crate) bindings: u32,
    /// Per binding: how the kernel reads it.
    pub(crate) kinds: Vec<BindingKind>,
    pub(crate) push_constant_bytes: u32,
    kernel: Kernel,
}

/// The host's layout must be the shader's: a descriptor of another kind than the module declares
/// crashes lavapipe (SIGBUS) rather than failing, and a specialization id the module does not
/// declare is silently ignored. Both are bugs in lfsn, not in its input.
fn check_against_shader(desc: &PipelineDesc, kinds: &[BindingKind]) {
    let name = desc.kernel.name();
    for &(b, kind) in desc.kernel.descriptors() {
        let host = match kinds[b as usize] {
            BindingKind::Storage => Descriptor::StorageBuffer,
            BindingKind::Uniform => Descriptor::UniformBuffer,
            BindingKind::Texel(_) => Descriptor::UniformTexelBuffer,
        };
        assert_eq!(
            host, kind,
            "{name}: binding {b} is a {kind:?} in the shader but a {host:?} in the layout"
        );
    }
    for (id, _) in &desc.spec {
        assert!(
            desc.kernel.spec_ids().contains(id),
            "{name}: specialization constant {id} is not declared by the shader (it declares {:?})",
            desc.kernel.spec_ids()
        );
    }
}

impl ComputePipeline {
    pub fn new(device: &Arc<Device>, desc: &PipelineDesc) -> Result<Self> {
        let raw_dev = &device.raw;
        // A layout without a binding the shader uses crashes some drivers: refuse it here.
        if let Some(&(b, _)) = desc
            .kernel
            .descriptors()
            .iter()
            .find(|&&(b, _)| b >= desc.bindings)
        {
            return Err(GpuError::Limit(format!(
                "{} uses binding {b} but the layout has {} bindings",
                desc.kernel.name(),
                desc.bindings
            )));
        }
        if let Some((b, _)) = desc.texels.iter().find(|(b, _)| *b >= desc.bindings) {
            return Err(GpuError::Limit(format!(
                "{}: texel binding {b} is outside its {} bindings",
                desc.kernel.name(),
                desc.bindings
            )));
        }
        // Uniform blocks are the shader's; texel bindings the description's; the rest storage.
        let kinds: Vec<BindingKind> = (0..desc.bindings)
            .map(|b| match desc.texels.iter().find(|(t, _)| *t == b) {
                Some(&(_, format)) => BindingKind::Texel(format),
                None if desc
                    .kernel
                    .descriptors()
                    .contains(&(b, Descriptor::UniformBuffer)) =>
                {
                    BindingKind::Uniform
                }
                None => BindingKind::Storage,
            })
            .collect();
        check_against_shader(desc, &kinds);
        let bindings: Vec<_> = kinds
            .iter()
            .enumerate()
            .map(|(b, kind)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b as u32)
                    .descriptor_type(kind.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let set_info = vk::DescriptorSetLayoutCreateInfo::default()
            .flags(vk::DescriptorSetLayoutCreateFlags::PUSH_DESCRIPTOR_KHR)
            .bindings(&bindings);
        // SAFETY: valid device; push descriptors were enabled at device creation.
        let set_layout = unsafe { raw_dev.create_descriptor_set_layout(&set_info, None) }
            .vk("vkCreateDescriptorSetLayout")?;
        let mut pipeline = ComputePipeline {
            device: device.clone(),
            raw: vk::Pipeline::null(),
            layout: vk::PipelineLayout::null(),
            set_layout,
            bindings: desc.bindings,
            kinds,
            push_constant_bytes: desc.kernel.push_constant_bytes(),
            kernel: desc.kernel,
        };
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .offset(0)
            .size(desc.kernel.push_constant_bytes())];
        let set_layouts = [set_layout];
        let mut layout_info = vk::PipelineLayoutCreateInfo::default().set_layouts(&set_layouts);
        if desc.kernel.push_constant_bytes() > 0 {
            layout_info = layout_info.push_constant_ranges(&ranges);
        }
        // SAFETY: valid device and layout info.
        pipeline.layout = unsafe { raw_dev.create_pipeline_layout(&layout_info, None) }
            .vk("vkCreatePipelineLayout")?;

        let words: Vec<u32> = desc
            .kernel
            .spirv_bytes()
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let module_info = vk::ShaderModuleCreateInfo::default().code(&words);
        // SAFETY: the SPIR-V was produced by shaderc at build time for this API version.
        let module = unsafe { raw_dev.create_shader_module(&module_info, None) }
            .vk("vkCreateShaderModule")?;

        let mut data = Vec::new();
        let mut entries = Vec::new();
        for (id, value) in &desc.spec {
            entries.push(vk::SpecializationMapEntry {
                constant_id: *id,
                offset: data.len() as u32,
                size: 4,
            });
            data.extend_from_slice(&value.bytes());
        }
        let spec_info = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(&data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main")
            .specialization_info(&spec_info);
        let info = vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(pipeline.layout);
        // SAFETY: all referenced objects are alive; the module may go once the pipeline exists.
        let created = unsafe {
            let r = raw_dev.create_compute_pipelines(device.pipeline_cache.raw, &[info], None);
            raw_dev.destroy_shader_module(module, None);
            r
        };
        pipeline.raw = created.map_err(|(_, e)| e).vk("vkCreateComputePipelines")?[0];
        Ok(pipeline)
    }

    /// The kernel it runs.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        // SAFETY: owners wait for submitted work before dropping pipelines; reverse creation order.
        unsafe {
            if self.raw != vk::Pipeline::null() {
                self.device.raw.destroy_pipeline(self.raw, None);
            }
            if self.layout != vk::PipelineLayout::null() {
                self.device.raw.destroy_pipeline_layout(self.layout, None);
            }
            self.device
                .raw
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
