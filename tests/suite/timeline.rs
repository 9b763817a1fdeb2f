//! The frame loop: pipelined and serial runs give exactly the frames of the synchronous path
//! (under the validation layer), and the host's wait on the timeline is what makes a frame's
//! output right.

use std::sync::Arc;

use lfsn::gpu::{Device, Instance, Validation};
use lfsn::net::{prepare_corners, GpuNet, Graph, Model, Precision, Weights};
use lfsn::render::{GpuRaycaster, MarchSettings, Rig, TransferFunction, CORNERS};
use lfsn::timeline::{FrameLoop, Pose};
use lfsn::volume::{Volume, Window};

fn device(validation: Validation) -> (Arc<Device>, Arc<std::sync::Mutex<Vec<String>>>) {
    let instance = Instance::new(validation).expect("Vulkan with the validation layer");
    let messages = instance.validation_messages();
    (
        Device::new(instance, &crate::common::settings()).unwrap(),
        messages,
    )
}

fn poses(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|i| Pose {
            azimuth_deg: 25.0 * i as f32,
            elevation_deg: 10.0 - 5.0 * i as f32,
            distance_mm: 240.0 + 10.0 * i as f32,
        })
        .collect()
}

#[test]
fn pipelined_and_serial_frames_equal_the_synchronous_path() {
    let (dev, messages) = device(Validation::Required);
    let volume = Volume::open("phantom:head:32", Window::Range).unwrap();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 32);
    let march = MarchSettings::default();
    let poses = poses(5);
    for precision in [Precision::F32, Precision::F16] {
        let weights = Weights::he_init(Model::Direct, 0, 4);
        let mut frame_loop =
            FrameLoop::new(&dev, &volume, &weights, &rig, precision, None).unwrap();
        let (pipelined, a) = frame_loop
            .run(&rig, &march, &tf, &poses, true, true)
            .unwrap();
        let (serial, b) = frame_loop
            .run(&rig, &march, &tf, &poses, false, true)
            .unwrap();
        assert_eq!((pipelined.frames, serial.frames), (5, 5));
        assert_eq!(pipelined.spans.len(), 10);
        let (a, b) = (a.unwrap(), b.unwrap());
        // The synchronous path: render, normalise on the host, synthesise.
        let mut rc = GpuRaycaster::new(&dev, &volume, None).unwrap();
        let graph = Graph::new(Model::Direct, 32, 32, 0).unwrap();
        let mut net = GpuNet::new(&dev, graph, &weights, precision).unwrap();
        for (i, p) in poses.iter().enumerate() {
            let mut r = rig.clone();
            (r.azimuth_deg, r.elevation_deg, r.distance) =
                (p.azimuth_deg, p.elevation_deg, p.distance_mm);
            let (px, _) = rc.render(&r, &CORNERS, &march, &tf).unwrap();
            let views: Vec<&[[f32; 4]]> = px.chunks(32 * 32).collect();
            let (expect, _) = net
                .run(&prepare_corners(&views, &weights, 32 * 32), None)
                .unwrap();
            assert!(
                a[i] == expect,
                "pipelined frame {i} ({precision:?}) differs"
            );
            assert!(b[i] == expect, "serial frame {i} ({precision:?}) differs");
        }
    }
    drop(dev);
    let m = messages.lock().unwrap();
    assert!(m.is_empty(), "validation messages: {m:?}");
}

/// The host reads a frame only after waiting for its synthesis on the timeline: without that
/// wait (a test knob) the loop hands out frames that are not the rendered ones.
#[test]
fn outputs_read_without_their_wait_are_wrong() {
    let (dev, _) = device(Validation::Off);
    let volume = Volume::open("phantom:head:32", Window::Range).unwrap();
    let tf = TransferFunction::preset("phantom").unwrap();
    let rig = Rig::framing(volume.extent_mm(), 32);
    let weights = Weights::he_init(Model::Direct, 0, 6);
    let mut frame_loop =
        FrameLoop::new(&dev, &volume, &weights, &rig, Precision::F32, None).unwrap();
    let poses = poses(6);
    let march = MarchSettings::default();
    let (_, good) = frame_loop
        .run(&rig, &march, &tf, &poses, true, true)
        .unwrap();
    frame_loop.skip_output_wait_for_test(true);
    let (_, raced) = frame_loop
        .run(&rig, &march, &tf, &poses, true, true)
        .unwrap();
    let (good, raced) = (good.unwrap(), raced.unwrap());
    let wrong = good.iter().zip(&raced).filter(|(g, r)| g != r).count();
    assert!(wrong > 0, "every frame came out right without its wait");
}
