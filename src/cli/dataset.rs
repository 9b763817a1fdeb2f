//! `lfsn dataset`: a light-field data set from a scene, with a progress bar; a rerun completes
//! an interrupted one.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use clap::Args;

use super::{open_device, print_json, CliError};
use crate::dataset::{generate, DatasetError};
use crate::render::Raycaster;
use crate::volume::Volume;

#[derive(Args, Debug)]
pub struct DatasetArgs {
    /// A scene (TOML file or built-in name).
    #[arg(long)]
    scene: String,
    /// Light fields to generate.
    #[arg(long)]
    count: usize,
    /// View width and height (a multiple of 16).
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the placements and clipping planes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Render on the reference backend instead of Vulkan.
    #[arg(long)]
    reference: bool,
    /// Write only the shards of the test split (the last 20%): the same light fields as the
    /// whole data set's, for `eval`, in a fifth of the time.
    #[arg(long)]
    test_only: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: DatasetArgs) -> Result<(), CliError> {
    let start = Instant::now();
    let device = if a.reference {
        None
    } else {
        Some(open_device()?)
    };
    let mut raycaster_for = |v: &Arc<Volume>| -> Result<Raycaster, DatasetError> {
        Ok(match &device {
            Some(d) => Raycaster::vulkan(d, v)?,
            None => Raycaster::reference(v.clone()),
        })
    };
    let bar = indicatif::ProgressBar::new(a.count as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} light fields, {per_sec}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut progress = |done: usize, _total: usize| bar.set_position(done as u64);
    let manifest = generate(
        &a.scene,
        &super::settings().data_dir,
        a.count,
        a.size,
        a.seed,
        a.test_only,
        &a.out,
        &mut raycaster_for,
        &mut progress,
    )?;
    bar.finish_and_clear();
    let ms = start.elapsed().as_secs_f64() * 1e3;
    if a.json {
        print_json(&serde_json::json!({
            "out": a.out, "manifest": manifest, "total_ms": ms,
            "ms_per_light_field": ms / a.count as f64,
        }));
    } else {
        eprintln!(
            "{} light fields ({} train, {} test) of {} at {}x{} in {:.1} s -> {}",
            manifest.count,
            manifest.train,
            manifest.count - manifest.train,
            manifest.scene,
            a.size,
            a.size,
            ms / 1e3,
            a.out.display()
        );
    }
    Ok(())
}
