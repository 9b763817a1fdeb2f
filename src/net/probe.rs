//! Start-up probe of the device's f16 storage conversions (kernels/f16probe.comp): which
//! rounding f32 -> f16 uses and whether denormals survive either way. The reference then
//! converts the same way, so f16-storage results stay bit-identical.

use std::sync::Arc;

use super::f16::{F16Model, Rounding};
use super::NetError;
use crate::gpu::{read_buffer, upload_buffer, Buffer, BufferUsage, Commands, ComputePipeline};
use crate::gpu::{Device, PipelineDesc, Timeline};
use crate::kernels::Kernel;

/// Values that tell the conversion models apart: halfway and near-halfway cases, denormal
/// results, values beyond the range, and pseudo-random values over the whole range.
fn test_values() -> Vec<f32> {
    let mut v = vec![
        0.0f32, -0.0, 1.0, -1.0, 65504.0, 65519.0, 65520.0, 1e9, -1e9,
    ];
    for e in -26..16 {
        let base = 2.0f32.powi(e);
        for m in [
            1.0f32,
            // Halfway between two f16 values (ties: even and odd), and just above it.
            1.0004883, 1.0014648, 1.0004884, 1.0009766, 1.3333334, 1.9999999,
        ] {
            v.push(base * m);
            v.push(-base * m);
        }
    }
    let mut s = 0x2545_f491_4f6c_dd1du64;
    for _ in 0..4096 {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        // Exponents from 2^-27 to 2^16, random mantissa and sign.
        let exp = 100 + (s >> 40) % 44;
        let bits = ((s & 1) << 31) as u32 | (exp as u32) << 23 | (s >> 9) as u32 & 0x7f_ffff;
        v.push(f32::from_bits(bits));
    }
    v
}

/// Runs the probe and returns the matching conversion model; an error when the device's
/// conversions match none (f16 storage is then unusable bit-exactly).
pub fn probe_f16(device: &Arc<Device>) -> Result<F16Model, NetError> {
    if !(device.caps().shader_float16 && device.caps().storage_buffer_16bit) {
        return Err(NetError::Invalid(format!(
            "{} lacks shaderFloat16 or 16-bit storage: use --precision f32",
            device.caps().name
        )));
    }
    let values = test_values();
    let all_bits: Vec<u16> = (0..=u16::MAX).collect();
    let bits_in = upload_buffer(device, "probe bits", bytemuck::cast_slice(&all_bits))?;
    let decoded = Buffer::new(device, "probe decoded", 65536 * 4, BufferUsage::Storage)?;
    let values_in = upload_buffer(device, "probe values", bytemuck::cast_slice(&values))?;
    let encoded = Buffer::new(
        device,
        "probe encoded",
        (values.len() as u64 * 2).next_multiple_of(4),
        BufferUsage::Storage,
    )?;
    let pipeline = ComputePipeline::new(
        device,
        &PipelineDesc {
            kernel: Kernel::F16probe,
            bindings: 4,
            texels: vec![],
            spec: vec![],
        },
    )?;
    let mut cmds = Commands::new(device)?;
    let mut timeline = Timeline::new(device)?;
    let groups = (values.len().max(65536) as u32).div_ceil(64);
    cmds.begin()?.dispatch(
        &pipeline,
        &[&bits_in, &decoded, &values_in, &encoded],
        bytemuck::bytes_of(&F16ProbePush {
            n_values: values.len() as u32,
        }),
        [groups, 1, 1],
    )?;
    cmds.submit_and_wait(&mut timeline)?;
    let dec_bytes = read_buffer(device, &decoded)?;
    let dec: &[f32] = bytemuck::cast_slice(&dec_bytes);
    let enc_bytes = read_buffer(device, &encoded)?;
    let enc: &[u16] = &bytemuck::cast_slice::<u8, u16>(&enc_bytes)[..values.len()];

    let load_matches = |keep: bool| {
        let m = F16Model {
            load_denormals: keep,
            ..F16Model::IEEE
        };
        all_bits.iter().all(|&b| {
            let expect = m.load(b);
            expect.is_nan() || expect.to_bits() == dec[b as usize].to_bits()
        })
    };
    let load_denormals = if load_matches(true) {
        true
    } else if load_matches(false) {
        false
    } else {
        return Err(NetError::Invalid(format!(
            "{}: f16 loads match no conversion model: use --precision f32",
            device.caps().name
        )));
    };
    for rounding in [Rounding::NearestEven, Rounding::TowardZero] {
        for store_denormals in [true, false] {
            let m = F16Model {
                rounding,
                store_denormals,
                load_denormals,
            };
            if values.iter().zip(enc).all(|(v, e)| m.store(*v) == *e) {
                return Ok(m);
            }
        }
    }
    Err(NetError::Invalid(format!(
        "{}: f16 stores match no conversion model: use --precision f32",
        device.caps().name
    )))
}

/// The push constants of kernels/f16probe.comp.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct F16ProbePush {
    pub n_values: u32,
}
