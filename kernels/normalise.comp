#version 460
// variants: f32=PREC:0
// variants: f16=PREC:1
//
// The network's corner input on the device: the 4 ray-cast corner views (premultiplied RGBA,
// views x height x width vec4) into the [16, H, W] tensor, channel 4v + c = (x - mean[c]) *
// inv_std[c], the same arithmetic as the host's prepare_corners (src/net/io.rs), so the frame
// loop's synthesis equals the synchronous path bit for bit.

#if PREC != 0
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define ST float16_t
#define STORE(v) float16_t(clamp((v), -65504.0, 65504.0))
#else
#define ST float
#define STORE(v) (v)
#endif

layout(local_size_x = 64) in;
layout(std430, set = 0, binding = 0) readonly buffer Views { vec4 views[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Input { ST corners[]; };
layout(push_constant) uniform Push {
    vec4 mean;
    vec4 inv_std;
    uint pixels;
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= 4u * pc.pixels) return;
    uint v = i / pc.pixels;
    uint p = i - v * pc.pixels;
    vec4 x = views[i];
    for (uint c = 0u; c < 4u; ++c) {
        precise float y = (x[c] - pc.mean[c]) * pc.inv_std[c];
        corners[(4u * v + c) * pc.pixels + p] = STORE(y);
    }
}
