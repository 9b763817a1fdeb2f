//! How a device converts between f32 and f16 storage, and the same conversions on the host, so
//! the reference reproduces the device bit for bit. Vulkan leaves the rounding of f32 -> f16 and
//! the treatment of f16 denormals to the implementation; `probe` (src/net/probe.rs) measures
//! them at start-up. Values beyond the f16 range saturate at +-65504 (our rule, applied before
//! the conversion on both sides): a stored tensor never holds inf.

/// The largest finite f16.
pub const F16_MAX: f32 = 65504.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rounding {
    NearestEven,
    TowardZero,
}

/// A device's f32 <-> f16 conversions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct F16Model {
    /// f32 -> f16 rounding.
    pub rounding: Rounding,
    /// Whether f32 -> f16 produces f16 denormals (else they flush to zero).
    pub store_denormals: bool,
    /// Whether f16 denormals load as their value (else as zero).
    pub load_denormals: bool,
}

impl F16Model {
    /// IEEE conversions: round to nearest even, denormals kept.
    pub const IEEE: F16Model = F16Model {
        rounding: Rounding::NearestEven,
        store_denormals: true,
        load_denormals: true,
    };

    /// f32 -> f16 bits as the device stores `clamp(x, -65504, 65504)`.
    pub fn store(&self, x: f32) -> u16 {
        let x = x.clamp(-F16_MAX, F16_MAX);
        let bits = match self.rounding {
            Rounding::NearestEven => half::f16::from_f32(x).to_bits(),
            Rounding::TowardZero => to_f16_toward_zero(x),
        };
        if !self.store_denormals && bits & 0x7c00 == 0 {
            bits & 0x8000
        } else {
            bits
        }
    }

    /// f16 bits -> f32 as the device loads them.
    pub fn load(&self, bits: u16) -> f32 {
        if !self.load_denormals && bits & 0x7c00 == 0 {
            return if bits & 0x8000 != 0 { -0.0 } else { 0.0 };
        }
        half::f16::from_bits(bits).to_f32()
    }

    /// The value a stored f32 reads back as.
    pub fn round_trip(&self, x: f32) -> f32 {
        self.load(self.store(x))
    }
}

/// f32 -> f16 truncating the mantissa (finite input within the f16 range).
fn to_f16_toward_zero(x: f32) -> u16 {
    let b = x.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32 - 127;
    let mant = b & 0x7f_ffff;
    if x == 0.0 || exp < -25 {
        return sign;
    }
    if exp >= -14 {
        let e = (exp + 15) as u16;
        return sign | (e << 10) | (mant >> 13) as u16;
    }
    // Denormal: value = m * 2^-24 with m = (1.mant) * 2^(exp + 24), truncated.
    let full = mant | 0x80_0000;
    let shift = (-exp - 14 + 13) as u32;
    sign | (full >> shift) as u16
}
