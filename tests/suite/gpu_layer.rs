//! The Vulkan layer: device report, timeline semaphores, timestamps and the on-disk pipeline
//! cache (a bad file is a miss, a good one is used).

use crate::common;

use lfsn::gpu::{
    upload_buffer, Buffer, BufferUsage, Commands, ComputePipeline, DeviceReport, PipelineDesc,
    SpecValue, TexelFormat, Timeline, TimestampPool,
};
use lfsn::kernels::{spec_id, Kernel};

#[test]
fn kernels_are_embedded() {
    assert!(Kernel::ALL.len() >= 4);
    for k in Kernel::ALL {
        let spv = k.spirv_bytes();
        assert_eq!(spv.len() % 4, 0);
        assert_eq!(
            u32::from_le_bytes(spv[..4].try_into().unwrap()),
            0x0723_0203,
            "{} is not SPIR-V",
            k.name()
        );
    }
}

#[test]
fn timeline_orders_submissions_and_timestamps_advance() {
    let gpu = common::gpu();
    let dev = &gpu.device;
    let report = DeviceReport::of(dev);
    assert!(report.timeline_semaphores && report.subgroup_size > 0);
    let src = upload_buffer(dev, "src", &[7u8; 4096]).unwrap();
    let dst = Buffer::new(dev, "dst", 4096, BufferUsage::Readback).unwrap();
    let mut timeline = Timeline::new(dev).unwrap();
    let stamps = TimestampPool::new(dev, 2).unwrap();
    let mut first = Commands::new(dev).unwrap();
    let mut second = Commands::new(dev).unwrap();
    first
        .begin()
        .unwrap()
        .reset_timestamps(&stamps)
        .timestamp(&stamps, 0);
    let v1 = first.submit(&[], &mut timeline).unwrap();
    let mut wait_on = Timeline::new(dev).unwrap();
    second
        .begin()
        .unwrap()
        .copy(&src, 0, &dst, 0, 4096)
        .timestamp(&stamps, 1);
    // The second submission waits for the first one's value on the first timeline.
    let v2 = second.submit(&[(&timeline, v1)], &mut wait_on).unwrap();
    wait_on.wait(v2).unwrap();
    assert!(timeline.value().unwrap() >= v1);
    assert_eq!(dst.mapped().unwrap()[..4096], [7u8; 4096]);
    let t = stamps.read_ns(2).unwrap();
    assert!(t[1] >= t[0], "timestamps went backwards: {t:?}");
    // A pipeline with a specialization constant.
    let p = ComputePipeline::new(
        dev,
        &PipelineDesc {
            kernel: Kernel::MacrocellBuild,
            bindings: 9,
            texels: lfsn::volume::volume_texels(),
            spec: vec![(spec_id::VOLUME_CHUNKS, SpecValue::U32(2))],
        },
    );
    assert!(p.is_ok());
    drop((p, first, second, src, dst, stamps, timeline, wait_on));
    gpu.finish();
}

#[test]
fn a_layout_missing_a_used_binding_is_refused() {
    let gpu = common::gpu();
    assert!(Kernel::MacrocellClassify
        .descriptors()
        .iter()
        .any(|&(b, _)| b == 3));
    let e = ComputePipeline::new(
        &gpu.device,
        &PipelineDesc {
            kernel: Kernel::MacrocellClassify,
            bindings: 3,
            texels: vec![],
            spec: vec![],
        },
    )
    .err()
    .expect("refused");
    assert!(e.to_string().contains("binding 3"), "{e}");
    gpu.finish();
}

/// Builds macrocell.comp's build pipeline with the given texel bindings and spec constants.
fn macrocell_build(texels: Vec<(u32, TexelFormat)>, spec: Vec<(u32, SpecValue)>) {
    let gpu = common::gpu();
    let desc = PipelineDesc {
        kernel: Kernel::MacrocellBuild,
        bindings: 9,
        texels,
        spec,
    };
    let _ = ComputePipeline::new(&gpu.device, &desc);
}

/// A layout whose descriptor kinds disagree with the shader's is a bug lfsn must name: lavapipe
/// would crash on it (SIGBUS) rather than refuse it.
#[test]
#[should_panic(expected = "binding 0 is a UniformTexelBuffer in the shader but a StorageBuffer")]
fn a_layout_of_the_wrong_descriptor_kind_is_named() {
    macrocell_build(vec![], vec![(spec_id::VOLUME_CHUNKS, SpecValue::U32(1))]);
}

/// A specialization constant the shader does not declare would be ignored without a word.
#[test]
#[should_panic(expected = "specialization constant 99 is not declared")]
fn an_undeclared_specialization_constant_is_named() {
    macrocell_build(lfsn::volume::volume_texels(), vec![(99, SpecValue::U32(1))]);
}

/// Images: a 3D R16 image and a 2D RGBA8 image survive a buffer -> image -> buffer round trip.
#[test]
fn image_round_trip() {
    use ash::vk;
    use lfsn::gpu::Image;
    let gpu = common::gpu();
    let dev = &gpu.device;
    for (extent, format, texel) in [
        ([9u32, 7, 5], vk::Format::R16_UINT, 2u64),
        ([33, 17, 1], vk::Format::R8G8B8A8_UNORM, 4),
    ] {
        let mut image = Image::new(dev, "test image", extent, format).unwrap();
        let n = image.bytes(texel) as usize;
        let data: Vec<u8> = (0..n).map(|i| (i * 31 % 251) as u8).collect();
        let src = upload_buffer(dev, "src", &data).unwrap();
        let dst = Buffer::new(dev, "dst", n as u64, BufferUsage::Readback).unwrap();
        let mut timeline = Timeline::new(dev).unwrap();
        let mut cmds = Commands::new(dev).unwrap();
        cmds.begin()
            .unwrap()
            .copy_to_image(&src, &mut image)
            .barrier()
            .copy_from_image(&mut image, &dst);
        cmds.submit_and_wait(&mut timeline).unwrap();
        assert_eq!(&dst.mapped().unwrap()[..n], &data[..], "{format:?}");
    }
    assert!(Image::new(dev, "too big", [1 << 20, 1, 1], vk::Format::R8_UNORM).is_err());
    gpu.finish();
}

/// The validation harness itself: a copy past the end of a buffer is reported and recorded.
#[test]
fn validation_messages_are_caught() {
    let gpu = common::gpu();
    let dev = &gpu.device;
    let a = Buffer::new(dev, "a", 64, BufferUsage::Storage).unwrap();
    let b = Buffer::new(dev, "b", 64, BufferUsage::Storage).unwrap();
    let mut cmds = Commands::new(dev).unwrap();
    cmds.begin().unwrap().copy(&a, 0, &b, 0, 4096);
    let msgs = gpu.messages();
    assert!(
        msgs.iter().any(|m| m.contains("vkCmdCopyBuffer")),
        "the layer reported nothing: {msgs:?}"
    );
}
