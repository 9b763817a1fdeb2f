#version 460
// variants: adamax=OP:1
// variants: layout=OP:2
//
// The optimiser's steps on the f32 master weights (src/train):
//   adamax  per parameter (PyTorch's Adamax): m = b1 * m + (1 - b1) * g;
//           u = max(b2 * u, |g| + eps); w = w - clr * (m / u), clr = lr / (1 - b1^t)
//   layout  one convolution's master weights [out][in][3][3] into the two layouts the
//           conv3x3 kernel reads: forward, [out block][in][tap][out in block], and for the
//           input gradient the transposed, flipped kernel w'[in][out][8 - tap], likewise blocked
//           (blocks of 4 channels).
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
// Four parameters an invocation: a storage-buffer access is a loop over the lanes, so a vec4
// access moves 4 values for the cost of one (the layout's length is a multiple of 4).
layout(std430, set = 0, binding = 0) buffer Params { vec4 w[]; };
layout(std430, set = 0, binding = 1) readonly buffer Grads { vec4 g[]; };
layout(std430, set = 0, binding = 2) buffer M { vec4 m[]; };
layout(std430, set = 0, binding = 3) buffer U { vec4 u[]; };
// u0 = (n / 4), f0 = (b1, b2, eps, clr); 1 - b1 is rounded once in f32
void main() {
    uint i = element();
    if (i >= pc.u0.x) return;
    float b1 = pc.f0.x, b2 = pc.f0.y, eps = pc.f0.z, clr = pc.f0.w;
    precise float one_minus_b1 = 1.0 - b1;
    vec4 gi = g[i];
    precise vec4 mi = b1 * m[i] + one_minus_b1 * gi;
    precise vec4 ag = abs(gi) + eps;
    precise vec4 scaled = b2 * u[i];
    vec4 ui = max(scaled, ag);
    vec4 q = mi / ui;
    precise vec4 wi = w[i] - clr * q;
    m[i] = mi;
    u[i] = ui;
    w[i] = wi;
}
#elif OP == 2
// An invocation per (4-block of one channel axis, other channel, tap): it gathers the block's
// 4 master values (texel fetches) and stores them as one vec4. Forward: blocks of 4 output
// channels; transposed (every convolution that has one has input channels in multiples of 4):
// blocks of 4 input channels.
layout(set = 0, binding = 0) uniform samplerBuffer master;
layout(std430, set = 0, binding = 1) writeonly buffer Fwd { vec4 fwd[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Bwd { vec4 bwd[]; };
// u0 = (cout, cin, offset of the weight in master, write the transposed layout)
float at(uint o, uint ci, uint k, uint cin) {
    return texelFetch(master, int(pc.u0.z + (o * cin + ci) * 9u + k)).x;
}
void main() {
    uint cout = pc.u0.x, cin = pc.u0.y;
    uint i = element();
    if (i >= cout * cin * 9u / 4u) return;
    // fwd[((ob * cin + ci) * 9 + k)] = master[4 ob + j][ci][k], j = 0..3
    uint k = i % 9u;
    uint ci = (i / 9u) % cin;
    uint ob = i / (9u * cin);
    fwd[i] = vec4(at(4u * ob, ci, k, cin), at(4u * ob + 1u, ci, k, cin),
                  at(4u * ob + 2u, ci, k, cin), at(4u * ob + 3u, ci, k, cin));
    if (pc.u0.w != 0u) {
        // bwd[((cb * cout + o) * 9 + 8 - k)] = master[o][4 cb + j][k]
        uint kb = i % 9u;
        uint o = (i / 9u) % cout;
        uint cb = i / (9u * cout);
        bwd[(cb * cout + o) * 9u + 8u - kb] =
            vec4(at(o, 4u * cb, kb, cin), at(o, 4u * cb + 1u, kb, cin),
                 at(o, 4u * cb + 2u, kb, cin), at(o, 4u * cb + 3u, kb, cin));
    }
}
#endif
