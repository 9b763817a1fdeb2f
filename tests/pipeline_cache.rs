//! The on-disk pipeline cache: saved at device teardown, used at the next start, and a bad file
//! (garbage, truncated, another device's) is a miss, never an error. Its own test binary: it sets
//! LFSN_PIPELINE_CACHE for the whole process.

mod common;

use lfsn::gpu::{ComputePipeline, DeviceReport, PipelineDesc};
use lfsn::kernels::Kernel;

#[test]
fn pipeline_cache_on_disk() {
    let dir = std::env::temp_dir().join(format!("lfsn-pcache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::env::set_var("LFSN_PIPELINE_CACHE", &dir);
    let open = || {
        let gpu = common::gpu();
        let loaded = DeviceReport::of(&gpu.device).pipeline_cache_from_disk;
        // Compile something so the cache has content.
        drop(
            ComputePipeline::new(
                &gpu.device,
                &PipelineDesc {
                    kernel: Kernel::MacrocellClassify,
                    bindings: 4,
                    texels: vec![],
                    spec: vec![],
                },
            )
            .unwrap(),
        );
        gpu.finish();
        loaded
    };
    assert!(!open(), "an empty directory cannot give a warm cache");
    let files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "expected one cache file, got {files:?}");
    assert!(open(), "the saved cache was not used");
    // Garbage, a truncated header, and a foreign device's header: each is a miss.
    let good = std::fs::read(&files[0]).unwrap();
    let mut foreign = good.clone();
    foreign[8] ^= 0xff;
    for bad in [
        b"not a pipeline cache".to_vec(),
        good[..20].to_vec(),
        foreign,
    ] {
        std::fs::write(&files[0], &bad).unwrap();
        assert!(!open(), "a bad cache file was accepted");
    }
    std::env::remove_var("LFSN_PIPELINE_CACHE");
}
