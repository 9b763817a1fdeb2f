//! lfsn: light-field synthesis of volume visualizations on Vulkan compute.
//!
//! Stages (one module each): [`gpu`] (the Vulkan layer), [`kernels`] (compiled SPIR-V),
//! [`volume`] (loading, phantoms, macro cells), [`render`] (rig, transfer function, ray caster and
//! its reference), [`rank`] (ranked volume images), [`net`] (the LFSN networks), [`scene`] (scene files), [`dataset`] (light-field data sets), [`eval`] (metrics),
//! [`engine`] (the API for embedding hosts) and [`ffi`] (its C ABI), [`lightfield`] (output files), [`settings`] (what the environment may set), [`cli`] (the `lfsn` command).

pub mod bound;
pub mod cli;
pub mod dataset;
pub mod engine;
pub mod eval;
pub mod ffi;
pub mod fsio;
pub mod gpu;
pub mod kernels;
pub mod layered;
pub mod lightfield;
pub mod net;
pub mod parallel;
pub mod plot;
pub mod rank;
pub mod render;
pub mod rng;
pub mod scene;
pub mod settings;
pub mod timeline;
pub mod tradeoff;
pub mod train;
pub mod verify;
pub mod volume;
