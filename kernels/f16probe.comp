#version 460
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
//
// Measures the device's f16 storage conversions, as conv3x3.comp uses them: every f16 bit
// pattern loaded as f32, and test values stored as f16 after the same saturation.

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Bits { float16_t bits_in[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Decoded { float decoded[]; };
layout(std430, set = 0, binding = 2) readonly buffer Values { float values[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Encoded { float16_t encoded[]; };

layout(push_constant) uniform Push { uint n_values; } pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < 65536u) {
        decoded[i] = float(bits_in[i]);
    }
    if (i < pc.n_values) {
        encoded[i] = float16_t(clamp(values[i], -65504.0, 65504.0));
    }
}
