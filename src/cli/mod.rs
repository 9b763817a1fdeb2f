//! The `lfsn` command: one file per subcommand; `main.rs` only dispatches.

mod dataset;
mod demo;
mod eval;
mod info;
mod init_weights;
mod profile;
mod rank;
mod render;
mod rig_args;
mod synth;
mod tradeoff;
mod train;
mod verify;

use std::sync::{Arc, Mutex, OnceLock};

use clap::{Parser, Subcommand};

use crate::gpu::{Device, GpuError, Instance};
use crate::settings::Settings;

/// Errors the command reports (each layer's error, plus bad arguments).
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Volume(#[from] crate::volume::VolumeError),
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
    #[error(transparent)]
    Output(#[from] crate::lightfield::OutputError),
    #[error(transparent)]
    Scene(#[from] crate::scene::SceneError),
    #[error(transparent)]
    Net(#[from] crate::net::NetError),
    #[error(transparent)]
    Rank(#[from] crate::rank::RankError),
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    #[error(transparent)]
    Train(#[from] crate::train::TrainError),
    #[error(transparent)]
    Layered(#[from] crate::layered::LayeredError),
    #[error(transparent)]
    Bound(#[from] crate::bound::BoundError),
    /// `lfsn verify` found the device computing something else than the reference.
    #[error("{0}")]
    Mismatch(String),
}

#[derive(Parser, Debug)]
#[command(
    name = "lfsn",
    version,
    about = "Light-field synthesis of volume visualizations on Vulkan compute"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Report the Vulkan device: driver, API, subgroups, f16, heaps and limits.
    Info(info::InfoArgs),
    /// Ray cast the views of a light field.
    Render(render::RenderArgs),
    /// Compute ranked volume images (ORVI/ERVI; approximate or exact rank pooling).
    Rank(rank::RankArgs),
    /// Generate a light-field data set from a scene (the paper's protocol), resumably.
    Dataset(dataset::DatasetArgs),
    /// SSIM, PSNR and MSE of synthesised views on a data set's test split, against bilinear
    /// blending of the corners.
    Eval(eval::EvalArgs),
    /// Write He-initialised network weights (for tests and benchmarks).
    InitWeights(init_weights::InitWeightsArgs),
    /// Synthesise a light field: render the sources, synthesise the other views (the network,
    /// bilinear blending, or layered reprojection), write the 36 views.
    Synth(synth::SynthArgs),
    /// Per-kernel GPU time, GFLOP/s and GB/s of a network, and a trace of one run.
    Profile(profile::ProfileArgs),
    /// The whole system on the built-in phantom with the shipped model, against ray casting
    /// all 36 views (writes demo-out/).
    Demo(demo::DemoArgs),
    /// What accuracy costs in time: a sweep of rendering and synthesis settings with its
    /// Pareto front, as tables and a plot.
    Tradeoff(tradeoff::TradeoffArgs),
    /// Train a network on a data set (Vulkan kernels, Adamax), with checkpoints and a curve.
    Train(train::TrainArgs),
    /// Check the device against the reference, kernel by kernel (exit status 1 on a mismatch).
    Verify(verify::VerifyArgs),
}

impl Cli {
    /// Parses the process's arguments, negative numbers included (see [`negative_values`]).
    pub fn parse_args() -> Self {
        Self::parse_from(negative_values(std::env::args_os()))
    }
}

/// Joins an option that takes a value with a following argument that looks like a negative
/// number or list (`-30`, `-1024,3071`, `-.5`) into `--option=VALUE`, so that every numeric
/// option takes negative values; clap alone reads such an argument as an unknown flag.
pub fn negative_values(
    args: impl IntoIterator<Item = std::ffi::OsString>,
) -> Vec<std::ffi::OsString> {
    let root = <Cli as clap::CommandFactory>::command();
    let args: Vec<std::ffi::OsString> = args.into_iter().collect();
    let mut out = Vec::with_capacity(args.len());
    let mut command = &root;
    let mut i = 0;
    while i < args.len() {
        let arg = &args[i];
        let text = arg.to_str().unwrap_or("");
        if i > 0 && !text.starts_with('-') {
            if let Some(sub) = command.find_subcommand(text) {
                command = sub;
            }
        }
        let next_negative = args.get(i + 1).and_then(|n| n.to_str()).is_some_and(|n| {
            n.strip_prefix('-')
                .and_then(|r| r.chars().next())
                .is_some_and(|c| c.is_ascii_digit() || c == '.')
        });
        let takes_value = |name: &str| {
            command.get_arguments().any(|a| {
                let named = a.get_long() == Some(name)
                    || a.get_all_aliases().is_some_and(|al| al.contains(&name));
                named && a.get_action().takes_values()
            })
        };
        if let Some(name) = text.strip_prefix("--") {
            if next_negative && !name.contains('=') && takes_value(name) {
                out.push(format!("{text}={}", args[i + 1].to_str().unwrap_or("")).into());
                i += 2;
                continue;
            }
        }
        out.push(arg.clone());
        i += 1;
    }
    out
}

/// Parses the arguments and runs the subcommand.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Render(a) => render::run(a),
        Command::Rank(a) => rank::run(a),
        Command::Dataset(a) => dataset::run(a),
        Command::Eval(a) => eval::run(a),
        Command::InitWeights(a) => init_weights::run(a),
        Command::Synth(a) => synth::run(a),
        Command::Profile(a) => profile::run(a),
        Command::Train(a) => train::run(a),
        Command::Tradeoff(a) => tradeoff::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Verify(a) => verify::run(a),
    }
}

/// Validation messages of every device the command opened (kept past the device's end, so
/// messages reported while it is destroyed are there too).
static VALIDATION: Mutex<Vec<Arc<Mutex<Vec<String>>>>> = Mutex::new(Vec::new());

/// The settings of this process's environment, read once (each bad value is said once, on
/// stderr, and keeps its default); the plots' font is set from them.
pub fn settings() -> &'static Settings {
    static SETTINGS: OnceLock<Settings> = OnceLock::new();
    SETTINGS.get_or_init(|| {
        let (settings, warnings) = Settings::from_env();
        for w in warnings {
            eprintln!("lfsn: {w}");
        }
        crate::plot::use_font(settings.font.clone());
        settings
    })
}

/// Opens the device the settings name (or the best one), with validation if they ask for it.
pub fn open_device() -> Result<Arc<Device>, GpuError> {
    let settings = settings();
    let instance = Instance::new(settings.validation)?;
    if let Ok(mut v) = VALIDATION.lock() {
        v.push(instance.validation_messages());
    }
    Device::new(instance, settings)
}

/// The validation messages recorded so far.
pub fn validation_messages() -> Vec<String> {
    let stores = VALIDATION.lock().map(|v| v.clone()).unwrap_or_default();
    stores
        .iter()
        .flat_map(|s| s.lock().map(|m| m.clone()).unwrap_or_default())
        .collect()
}

/// Prints one JSON object on stdout.
pub(crate) fn print_json(v: &serde_json::Value) {
    println!(
        "{}",
        serde_json::to_string_pretty(v).unwrap_or_else(|_| "{}".into())
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(negative_values(args.iter().map(std::ffi::OsString::from)))
    }

    /// Every option of every subcommand that takes a value takes a negative one: the parse may
    /// fail on the value (out of range, not a path) but never reads it as an unknown flag.
    #[test]
    fn every_option_takes_negative_values() {
        let root = Cli::command();
        let mut checked = 0;
        for sub in root.get_subcommands() {
            for a in sub.get_arguments() {
                let (Some(long), true) = (a.get_long(), a.get_action().takes_values()) else {
                    continue;
                };
                for value in ["-30", "-1024,3071", "-.5"] {
                    let opt = format!("--{long}");
                    if let Err(e) = parse(&["lfsn", sub.get_name(), &opt, value]) {
                        assert!(
                            e.kind() != clap::error::ErrorKind::UnknownArgument,
                            "{} {opt} {value}: {e}",
                            sub.get_name()
                        );
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "only {checked} options checked");
    }

    #[test]
    fn negative_values_reach_the_options() {
        let cli = parse(&[
            "lfsn",
            "render",
            "--volume",
            "phantom:head",
            "--window",
            "-1024,3071",
            "--azimuth",
            "-30",
        ])
        .unwrap();
        let text = format!("{cli:?}");
        assert!(text.contains("\"-1024,3071\""), "{text}");
        assert!(text.contains("azimuth: Some(-30.0)"), "{text}");
        // A flag followed by a negative number is still an error, not a value.
        assert!(parse(&["lfsn", "render", "--volume", "phantom:head", "--json", "-3"]).is_err());
    }
}
