#version 460
// variants: adamax=OP:1 layout=OP:2
//
// The optimiser's steps on the f32 master weights (src/train):
//   adamax  per parameter (PyTorch's Adamax): m = b1 * m + (1 - b1) * g;
//           u = max(b2 * u, |g| + eps); w = w - clr * (m / u), clr = lr / (1 - b1^t)
//   layout  one convolution's master weights [out][in][3][3] into the two layouts the
//           conv3x3 kernel reads: forward, [out block][in][tap][out in block], and for the
//           input gradient the transposed, flipped kernel w'[in][out][8 - tap], likewise blocked.
// The division has the Vulkan precision of 2.5 ULP, so the Rust twin is checked within that
// bound; everything else is exact.

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    uvec4 u0;
    vec4 f0;
} pc;

uint element() {
    return (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
}

#if OP == 1
layout(std430, set = 0, binding = 0) buffer Params { float w[]; };
layout(std430, set = 0, binding = 1) readonly buffer Grads { float g[]; };
layout(std430, set = 0, binding = 2) buffer M { float m[]; };
layout(std430, set = 0, binding = 3) buffer U { float u[]; };
// u0 = (n), f0 = (b1, b2, eps, clr); 1 - b1 is rounded once in f32
void main() {
    uint i = element();
    if (i >= pc.u0.x) return;
    float b1 = pc.f0.x, b2 = pc.f0.y, eps = pc.f0.z, clr = pc.f0.w;
    precise float one_minus_b1 = 1.0 - b1;
    float gi = g[i];
    precise float mi = b1 * m[i] + one_minus_b1 * gi;
    precise float ag = abs(gi) + eps;
    precise float scaled = b2 * u[i];
    float ui = max(scaled, ag);
    float q = mi / ui;
    precise float wi = w[i] - clr * q;
    m[i] = mi;
    u[i] = ui;
    w[i] = wi;
}
#elif OP == 2
layout(std430, set = 0, binding = 0) readonly buffer Master { float master[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Fwd { float fwd[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Bwd { float bwd[]; };
// u0 = (cout, cin, offset of the weight in master, write the transposed layout)
void main() {
    uint cout = pc.u0.x, cin = pc.u0.y;
    uint i = element();
    if (i >= cout * cin * 9u) return;
    uint o = i / (cin * 9u);
    uint ci = (i / 9u) % cin;
    uint k = i % 9u;
    float v = master[pc.u0.z + i];
    fwd[(((o / 4u) * cin + ci) * 9u + k) * 4u + o % 4u] = v;
    if (pc.u0.w != 0u) {
        bwd[(((ci / 4u) * cout + o) * 9u + (8u - k)) * 4u + ci % 4u] = v;
    }
}
#endif
