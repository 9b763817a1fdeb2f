#version 460
// Only benches/stores.rs uses it (cargo feature bench-kernels):
// bench-variants: f32=WIDE:0
// bench-variants: u64=WIDE:1
//
// The cost of a lane's stores by width (benches/stores.rs): 36 stores of 16 bytes a lane as
// vec4 (WIDE=0), or the same bytes as 18 stores of u64vec4 (WIDE=1), each store to its own
// plane `stride` 4-vectors apart, as the Winograd input transform stores V. On lavapipe a
// storage-buffer store is a loop over the lanes, one iteration per lane storing its components
// one by one, so the width of a component sets the cost per byte.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
layout(local_size_x = 64) in;
#if WIDE
layout(std430, set = 0, binding = 0) writeonly buffer Out { u64vec4 out8[]; };
#else
layout(std430, set = 0, binding = 0) writeonly buffer Out { vec4 out4[]; };
#endif
layout(push_constant) uniform Push { uint stride; } pc;

void main() {
    uint id = gl_GlobalInvocationID.x;
    vec4 v = vec4(float(id), 1.0, 2.0, 3.0);
#if WIDE
    [[unroll]] for (uint k = 0u; k < 18u; ++k) {
        uvec4 a = floatBitsToUint(v + float(2u * k));
        uvec4 b = floatBitsToUint(v + float(2u * k + 1u));
        out8[k * pc.stride + id] = u64vec4(packUint2x32(a.xy), packUint2x32(a.zw),
                                           packUint2x32(b.xy), packUint2x32(b.zw));
    }
#else
    [[unroll]] for (uint k = 0u; k < 36u; ++k) out4[k * pc.stride + id] = v + float(k);
#endif
}
