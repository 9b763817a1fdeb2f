//! The `lfsn` command: one file per subcommand; `main.rs` only dispatches.

mod info;
mod render;

use std::sync::Arc;

use clap::{Parser, Subcommand};

use crate::gpu::{Device, DevicePreference, GpuError, Instance, Validation};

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
}

/// Parses the arguments and runs the subcommand.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Info(a) => info::run(a),
        Command::Render(a) => render::run(a),
    }
}

/// Opens the device `LFSN_DEVICE` names (or the best one), with validation if
/// `LFSN_VALIDATION=1`.
pub fn open_device() -> Result<Arc<Device>, GpuError> {
    let instance = Instance::new(Validation::from_env())?;
    Device::new(instance, &DevicePreference::from_env())
}

/// Prints one JSON object on stdout.
pub(crate) fn print_json(v: &serde_json::Value) {
    println!(
        "{}",
        serde_json::to_string_pretty(v).unwrap_or_else(|_| "{}".into())
    );
}
