//! The precision variants of the network kernels.

use serde::Serialize;

/// How the kernels store and compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// f32 storage and arithmetic.
    F32,
    /// f16 storage (tensors and weights), f32 arithmetic: bit-exact against the reference.
    F16,
    /// f16 storage and f16 arithmetic: within a stated bound of the f32 reference.
    F16Arith,
}

impl Precision {
    pub const ALL: [Precision; 3] = [Precision::F32, Precision::F16, Precision::F16Arith];

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "f32" => Some(Precision::F32),
            "f16" => Some(Precision::F16),
            "f16-arith" => Some(Precision::F16Arith),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
            Precision::F16Arith => "f16-arith",
        }
    }

    /// Bytes per stored value.
    pub fn bytes(self) -> u64 {
        match self {
            Precision::F32 => 4,
            Precision::F16 | Precision::F16Arith => 2,
        }
    }
}
