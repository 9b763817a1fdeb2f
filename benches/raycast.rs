//! Ray-caster benchmark, the peer's job (docs/paper.md): the MNI volume at 256 x 256, step 0.5 voxel, the sparse MRI
//! transfer function; ms per view with and without empty-space skipping (and their ratio) and
//! ms per 36-view light field, in one run, for the peer's two framings (bounding-sphere
//! framing ~690 voxels, and 345 voxels).
//!
//! `cargo bench --bench raycast` (set LFSN_BENCH_VOLUME to use another volume, LFSN_BENCH_RUNS
//! for the number of timed runs, default 7; the first, untimed run pays the pipeline compile;
//! LFSN_BENCH_VIEW=anchors looks along the peer script's direction, azimuth 31 and elevation
//! 18.9 degrees, instead of the rig's default, azimuth and elevation 0).
//! LFSN_BENCH_FRAMING=bounding_sphere or close_345 runs that framing alone.
//! Times are GPU timestamps of the ray-casting dispatches, medians (and minima) over the runs.
//! Skip and no-skip alternate within each run; `skip_speedup_paired` is the median over the runs
//! of each run's own ratio, which a machine whose speed drifts between runs disturbs least.

use lfsn::render::{MarchSettings, Raycaster, Rig, TransferFunction, VIEWS};

#[path = "common.rs"]
mod common;
use common::median;

/// The peer's two framings, by the names the JSON and LFSN_BENCH_FRAMING use: the bounding
/// sphere's distance and 345 mm.
const FRAMINGS: [&str; 2] = ["bounding_sphere", "close_345"];

fn main() {
    let runs = common::runs(7);
    let only = std::env::var("LFSN_BENCH_FRAMING").ok();
    if let Some(f) = only.as_deref() {
        if !FRAMINGS.contains(&f) {
            let names = FRAMINGS.join(" or ");
            eprintln!("benchmark: LFSN_BENCH_FRAMING must be {names}, not {f:?}");
            std::process::exit(2)
        }
    }
    let volume = common::volume();
    let device = lfsn::cli::open_device().expect("a Vulkan device");
    let mut raycaster = Raycaster::vulkan(&device, &volume).expect("upload");
    let tf = TransferFunction::preset("mri-sparse").unwrap();
    let views: Vec<usize> = (0..VIEWS).collect();
    let mut rows = Vec::new();
    let (azimuth_deg, elevation_deg) = match std::env::var("LFSN_BENCH_VIEW").as_deref() {
        Ok("anchors") => (31.0, 18.9),
        Ok("default") | Err(_) => (0.0, 0.0),
        Ok(other) => {
            eprintln!("benchmark: LFSN_BENCH_VIEW must be anchors or default, not {other:?}");
            std::process::exit(2)
        }
    };
    let framed = Rig {
        azimuth_deg,
        elevation_deg,
        ..Rig::framing(volume.extent_mm(), 256)
    };
    for (framing, distance) in FRAMINGS.into_iter().zip([framed.distance, 345.0]) {
        if only.as_deref().is_some_and(|f| f != framing) {
            continue;
        }
        let rig = Rig {
            distance,
            ..framed.clone()
        };
        // Skip and no-skip alternate within each run, so both see the same machine load.
        let on = MarchSettings::default();
        let off = MarchSettings { skip: false, ..on };
        raycaster
            .render(&rig, &views, &on, &tf)
            .expect("warm-up render");
        raycaster
            .render(&rig, &views, &off, &tf)
            .expect("warm-up render");
        let (mut t_on, mut t_off) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            t_on.push(
                raycaster
                    .render(&rig, &views, &on, &tf)
                    .expect("render")
                    .1
                    .ms_per_view,
            );
            t_off.push(
                raycaster
                    .render(&rig, &views, &off, &tf)
                    .expect("render")
                    .1
                    .ms_per_view,
            );
        }
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        let (min_on, min_off) = (min(&t_on), min(&t_off));
        let paired = median(t_off.iter().zip(&t_on).map(|(off, on)| off / on).collect());
        let per_view = [median(t_on), median(t_off)];
        rows.push(serde_json::json!({
            "framing": framing,
            "distance_mm": distance,
            "ms_per_view_skip": per_view[0],
            "ms_per_view_skip_min": min_on,
            "ms_per_view_noskip_min": min_off,
            "ms_per_view_noskip": per_view[1],
            "skip_speedup": per_view[1] / per_view[0],
            "skip_speedup_paired": paired,
            "ms_per_lightfield_skip": per_view[0] * VIEWS as f64,
            "ms_per_lightfield_noskip": per_view[1] * VIEWS as f64,
        }));
    }
    let report = serde_json::json!({
        "bench": "raycast",
        "device": device.caps().name,
        "volume": volume.source,
        "size": 256,
        "step_voxels": 0.5,
        "transfer_function": "mri-sparse",
        "azimuth_deg": azimuth_deg,
        "elevation_deg": elevation_deg,
        "runs": runs,
        "results": rows,
    });
    println!("{}", serde_json::to_string_pretty(&report).unwrap());
}
