//! Shared by the benchmarks: run count, medians, and the benchmark volume.

use lfsn::volume::{Volume, Window};

/// LFSN_BENCH_RUNS, else `default`.
pub fn runs(default: usize) -> usize {
    std::env::var("LFSN_BENCH_RUNS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(default)
}

/// The comma-separated values of environment variable `var`, else of `default` (the benches
/// with lists of knobs use it; the others include this file too).
#[allow(dead_code)]
pub fn env_list<T: std::str::FromStr>(var: &str, default: &str) -> Vec<T> {
    std::env::var(var)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// LFSN_BENCH_BLENDS: "auto", "weights" or "visibility" separated by commas, default "auto".
#[allow(dead_code)]
pub fn blends() -> Vec<lfsn::layered::BlendChoice> {
    use lfsn::layered::BlendChoice;
    env_list::<String>("LFSN_BENCH_BLENDS", "auto")
        .iter()
        .map(|b| match b.as_str() {
            "auto" => BlendChoice::Auto,
            "weights" => BlendChoice::Weights,
            "visibility" => BlendChoice::Visibility,
            _ => panic!("LFSN_BENCH_BLENDS: {b} is not auto, weights or visibility"),
        })
        .collect()
}

/// LFSN_BENCH_REFINE: "off" or refinement alphas separated by commas (layered synthesis
/// without, and with the refinement of rays whose composite reaches each alpha), default "off".
#[allow(dead_code)]
pub fn refines() -> Vec<Option<f32>> {
    env_list::<String>("LFSN_BENCH_REFINE", "off")
        .iter()
        .map(|r| match r.as_str() {
            "off" => None,
            a => Some(
                a.parse()
                    .unwrap_or_else(|_| panic!("LFSN_BENCH_REFINE: {a} is not off or an alpha")),
            ),
        })
        .collect()
}

/// LFSN_BENCH_REFINE_FLOOR: the refinement's floor (`LayeredSettings::refine_floor`), "off" or
/// an alpha, default 1/255.
#[allow(dead_code)]
pub fn refine_floor() -> Option<f32> {
    match std::env::var("LFSN_BENCH_REFINE_FLOOR").as_deref() {
        Err(_) => Some(lfsn::layered::DEFAULT_REFINE_FLOOR),
        Ok("off") => None,
        Ok(a) => Some(
            a.parse()
                .unwrap_or_else(|_| panic!("LFSN_BENCH_REFINE_FLOOR: {a} is not off or an alpha")),
        ),
    }
}

/// Where the built-in MNI scenes find their volume (LFSN_DATA_DIR, else ../shared/data).
#[allow(dead_code)]
pub fn data_dir() -> std::path::PathBuf {
    lfsn::cli::settings().data_dir.clone()
}

/// LFSN_BENCH_VOLUME, else the MNI volume; exits with the error when it cannot be read.
pub fn volume() -> Volume {
    let path = std::env::var("LFSN_BENCH_VOLUME")
        .unwrap_or_else(|_| "../shared/data/mni152_t1_1mm.nii.gz".into());
    Volume::open(&path, Window::Range).unwrap_or_else(|e| {
        eprintln!("benchmark: {e}");
        std::process::exit(1)
    })
}
