#version 460
//
// The device's f32 multiply-add ceiling: 16 independent vec4 multiply-add chains per
// invocation, unrolled, so nothing but arithmetic runs. `benches/net.rs` states the convolution
// kernels' efficiency against it. (lavapipe does not fuse GLSL fma(): each is a multiply and an
// add, counted as 2 flops either way.)

layout(local_size_x = 64) in;
layout(std430, set = 0, binding = 0) writeonly buffer Out { vec4 sink[]; };
layout(push_constant) uniform Push { uint iterations; float k; } pc;

#define STEP a0 = a0 * k + b; a1 = a1 * k + b; a2 = a2 * k + b; a3 = a3 * k + b; \
             a4 = a4 * k + b; a5 = a5 * k + b; a6 = a6 * k + b; a7 = a7 * k + b; \
             a8 = a8 * k + b; a9 = a9 * k + b; aa = aa * k + b; ab = ab * k + b; \
             ac = ac * k + b; ad = ad * k + b; ae = ae * k + b; af = af * k + b;

void main() {
    uint id = gl_GlobalInvocationID.x;
    vec4 b = vec4(float(id) * 1e-7);
    vec4 k = vec4(pc.k);
    vec4 a0 = b + 0.1, a1 = b + 0.2, a2 = b + 0.3, a3 = b + 0.4;
    vec4 a4 = b + 0.5, a5 = b + 0.6, a6 = b + 0.7, a7 = b + 0.8;
    vec4 a8 = b + 0.9, a9 = b + 1.0, aa = b + 1.1, ab = b + 1.2;
    vec4 ac = b + 1.3, ad = b + 1.4, ae = b + 1.5, af = b + 1.6;
    for (uint i = 0u; i < pc.iterations; ++i) {
        STEP STEP STEP STEP
    }
    sink[id] = ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))
             + ((a8 + a9) + (aa + ab)) + ((ac + ad) + (ae + af));
}
