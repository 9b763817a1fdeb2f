//! The integration tests, one binary with a module per area (one link instead of one per file).
//! Every test opens its own device, so they run side by side; none may change the process's
//! environment (tests/pipeline_cache.rs, which must, is its own binary).

#[path = "../common/mod.rs"]
mod common;

mod atomic_writes;
mod bound;
mod c_host;
mod cli;
mod dataset;
mod effects;
mod gpu_layer;
mod hostile_inputs;
mod layered;
mod metrics;
mod net_activity;
mod net_cli;
mod net_hard;
mod net_vulkan;
mod net_weights;
mod net_winograd;
mod quilt;
mod rank_reference;
mod rank_vulkan;
mod raycast_hard;
mod raycast_reference;
mod render_setup;
mod rigs;
mod scene;
mod timeline;
mod tradeoff;
mod train_cli;
mod train_reference;
mod train_vulkan;
mod verify;
mod volume_formats;
mod volume_loading;
