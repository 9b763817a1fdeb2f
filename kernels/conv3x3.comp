#version 460
// variants: f32=PREC:0 f32_up=PREC:0,UPSAMPLE:1 f16=PREC:1 f16_up=PREC:1,UPSAMPLE:1 f16a=PREC:2 f16a_up=PREC:2,UPSAMPLE:1
//
// Fused 3x3 convolution (stride 1, zero padding 1) + bias + ReLU of the LFSN networks, with
// what SPEC §4 puts around it fused in:
//   UPSAMPLE=1  the input is the align_corners bilinear x2 upsampling of a half-size tensor,
//               sampled while loading (the decoders' third conv);
//   POOL        the output is also written 2x2-average-pooled (the encoders' second conv);
//   RESIDUAL    a tensor is added after the ReLU, channel o taking channel o mod res_c (skips,
//               tiled repeats, the volume branch's final add);
//   WRITE_OUT   the full-size output is written (off where only the pooled one is read).
// Precision: PREC=0 f32 storage and arithmetic; PREC=1 f16 storage, f32 arithmetic; PREC=2 f16
// storage and f16 arithmetic. Stored values saturate at +-65504 before the f16 conversion.
//
// Work split: an invocation computes a 2x2 block of output pixels for 8 output channels (eight
// vec4 accumulators, one per channel, one component per pixel); a workgroup shares one block of
// 8 output channels (gl_WorkGroupID.z). Per input channel an invocation loads its 4x4 input
// window once (with upsampling: the 3x3 half-size neighbourhood it interpolates from) and uses
// it for 9 taps x 4 pixels x 8 channels. The 18 weight vectors of an input channel are the same
// for the whole subgroup: each lane loads a different one and subgroupBroadcast hands them
// round, so a subgroup issues ceil(18 / SG) weight loads instead of 18.
//
// Accumulation order (the Rust reference, src/net/reference.rs, follows it): per output value,
// acc = bias; for ci, for ky, for kx: acc = acc + w * x, every product and sum rounded (precise:
// no FMA contraction), padding taking part as x = 0.

#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require

#ifndef UPSAMPLE
#define UPSAMPLE 0
#endif

#if PREC != 0
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define ST float16_t
#define WT4 f16vec4
// f16 weights travel as bits (a subgroup broadcast of f16 types needs an extra feature).
#define WBITS uvec2
#define WDECODE(v) f16vec4(unpackFloat2x16((v).x), unpackFloat2x16((v).y))
#define STORE(v) float16_t(clamp((v), -65504.0, 65504.0))
#else
#define ST float
#define WT4 vec4
#define WBITS vec4
#define WDECODE(v) (v)
#define STORE(v) (v)
#endif

#if PREC == 2
#define AT float16_t
#define AV4 f16vec4
#else
#define AT float
#define AV4 vec4
#endif

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;
layout(constant_id = 3) const bool POOL = false;
layout(constant_id = 4) const bool RESIDUAL = false;
layout(constant_id = 5) const bool WRITE_OUT = true;
// The subgroup size (at least 8): lanes of a subgroup are consecutive invocations of a row.
layout(constant_id = 6) const uint SG = 8u;

layout(std430, set = 0, binding = 0) readonly buffer In { ST x_in[]; };
// Weights by [output-channel block][input channel][tap ky*3+kx][channel in block], as two
// 4-vectors per tap, padded by 64 vectors so every lane's load stays inside.
layout(std430, set = 0, binding = 1) readonly buffer Weights { WBITS wt[]; };
layout(std430, set = 0, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Out { ST y_out[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Pooled { ST y_pool[]; };
layout(std430, set = 0, binding = 5) readonly buffer Residual { ST res[]; };

layout(push_constant) uniform Push {
    uint cin;
    uint cout;
    uint height;   // output size
    uint width;
    uint in_h;     // input tensor size (half the output's when upsampling)
    uint in_w;
    uint res_c;    // residual channels
    uint pad_;
    float up_sy;   // align_corners source step: (in - 1) / (out - 1)
    float up_sx;
} pc;

// Weight vector i (0..17) of the current input channel, from the lane that loaded it.
#define WEIGHT(i) WDECODE(subgroupBroadcast((i) < SG ? r0 : ((i) < 2u * SG ? r1 : r2), (i) % SG))

// One tap of the 3x3 kernel: 8 output channels times the 4 pixels of the block.
#define TAP(k, X)                                                                    \
    {                                                                                \
        WT4 wa = WEIGHT(2u * (k));                                                   \
        WT4 wb = WEIGHT(2u * (k) + 1u);                                              \
        AV4 xv = (X);                                                                \
        a0 = a0 + AT(wa.x) * xv; a1 = a1 + AT(wa.y) * xv;                            \
        a2 = a2 + AT(wa.z) * xv; a3 = a3 + AT(wa.w) * xv;                            \
        a4 = a4 + AT(wb.x) * xv; a5 = a5 + AT(wb.y) * xv;                            \
        a6 = a6 + AT(wb.z) * xv; a7 = a7 + AT(wb.w) * xv;                            \
    }

bvec4 in_range(ivec4 v, int n) {
    return bvec4(uvec4(greaterThanEqual(v, ivec4(0))) & uvec4(lessThan(v, ivec4(n))));
}

#if UPSAMPLE
// Per window column (or row) d: whether it lies inside the output, whether its interpolation
// pair starts at the first of the three half-size columns (else the second), and its weight.
struct Axis4 {
    bvec4 inside;
    bvec4 first;
    vec4 f;
};

// The 4 window positions 2b-1 .. 2b+2 along an axis of n output samples upsampled from
// n / 2: source position p * step, pair start floor of it (b - 1 or b, see below).
Axis4 axis4(uint b, uint n, float step) {
    Axis4 a;
    for (uint d = 0u; d < 4u; ++d) {
        int p = int(2u * b) - 1 + int(d);
        a.inside[d] = p >= 0 && p < int(n);
        precise float s = float(max(p, 0)) * step;
        uint lo = uint(s);
        precise float f = s - float(lo);
        a.first[d] = lo + 1u == b;
        a.f[d] = f;
    }
    return a;
}

// The horizontal interpolations of one half-size row (columns b-1, b, b+1) at the 4 window
// columns: a + f * (b - a) over the column pair each one uses.
vec4 row_lerp(vec3 r, Axis4 ax) {
    vec4 a = mix(vec4(r.y), vec4(r.x), ax.first);
    vec4 b = mix(vec4(r.z), vec4(r.y), ax.first);
    precise vec4 v = a + ax.f * (b - a);
    return v;
}

// Window row d: the vertical interpolation of the two half-size rows it uses.
AV4 window_row(uint d, vec4 h0, vec4 h1, vec4 h2, Axis4 ay, Axis4 ax) {
    vec4 top = ay.first[d] ? h0 : h1;
    vec4 bottom = ay.first[d] ? h1 : h2;
    precise vec4 v = top + ay.f[d] * (bottom - top);
    // Padding is an exact +0 (selects, not multiplies), like the reference's.
    v = ay.inside[d] ? mix(vec4(0.0), v, ax.inside) : vec4(0.0);
    return AV4(v);
}
#endif

void store_channel(uint oc, AV4 acc, uint bx, uint by, int x0, int y0) {
    uint h = pc.height;
    uint w = pc.width;
    precise float v[4];
    for (uint p = 0u; p < 4u; ++p) {
        uint y = uint(y0) + (p >> 1u);
        uint x = uint(x0) + (p & 1u);
        float a = float(acc[p]);
        v[p] = a > 0.0 ? a : 0.0;
        bool inside = y < h && x < w;
        if (RESIDUAL && inside) {
            v[p] = v[p] + float(res[((oc % pc.res_c) * h + y) * w + x]);
        }
        if (WRITE_OUT && inside) {
            y_out[(oc * h + y) * w + x] = STORE(v[p]);
        }
    }
    if (POOL && uint(y0) + 1u < h && uint(x0) + 1u < w) {
        precise float pooled = ((v[0] + v[1]) + (v[2] + v[3])) * 0.25;
        y_pool[(oc * (h / 2u) + by) * (w / 2u) + bx] = STORE(pooled);
    }
}

void main() {
    uint bx = gl_GlobalInvocationID.x;
    uint by = gl_GlobalInvocationID.y;
    uint ob = gl_WorkGroupID.z;
    int x0 = int(2u * bx);
    int y0 = int(2u * by);
    uint lane = gl_SubgroupInvocationID;
    // Invocations past the image edge stay to the end: their lanes load weights for the rest.

    // Accumulators: channel j of the block in a_j, its 4 pixels (00, 01, 10, 11) in x, y, z, w.
    precise AV4 a0 = AV4(AT(bias[8u * ob + 0u]));
    precise AV4 a1 = AV4(AT(bias[8u * ob + 1u]));
    precise AV4 a2 = AV4(AT(bias[8u * ob + 2u]));
    precise AV4 a3 = AV4(AT(bias[8u * ob + 3u]));
    precise AV4 a4 = AV4(AT(bias[8u * ob + 4u]));
    precise AV4 a5 = AV4(AT(bias[8u * ob + 5u]));
    precise AV4 a6 = AV4(AT(bias[8u * ob + 6u]));
    precise AV4 a7 = AV4(AT(bias[8u * ob + 7u]));

#if UPSAMPLE
    Axis4 ax = axis4(bx, pc.width, pc.up_sx);
    Axis4 ay = axis4(by, pc.height, pc.up_sy);
    // The half-size columns and rows b-1, b, b+1, clamped (a clamped one is never weighted in
    // where it differs from the edge sample the reference clamps to).
    uvec3 cols = uvec3(clamp(ivec3(int(bx) - 1, int(bx), int(bx) + 1), 0, int(pc.in_w) - 1));
    uvec3 rows = uvec3(clamp(ivec3(int(by) - 1, int(by), int(by) + 1), 0, int(pc.in_h) - 1));
#else
    // Window columns and rows 2b-1 .. 2b+2, clamped, and which of them are padding.
    ivec4 xs = ivec4(x0 - 1, x0, x0 + 1, x0 + 2);
    ivec4 ys = ivec4(y0 - 1, y0, y0 + 1, y0 + 2);
    bvec4 x_in_range = in_range(xs, int(pc.width));
    bvec4 y_in_range = in_range(ys, int(pc.height));
    uvec4 xc = uvec4(clamp(xs, ivec4(0), ivec4(int(pc.width) - 1)));
    uvec4 yc = uvec4(clamp(ys, ivec4(0), ivec4(int(pc.height) - 1)));
#endif

    for (uint ci = 0u; ci < pc.cin; ++ci) {
        uint wbase = (ob * pc.cin + ci) * 18u;
        WBITS r0 = wt[wbase + lane];
        WBITS r1 = SG < 18u ? wt[wbase + SG + lane] : r0;
        WBITS r2 = 2u * SG < 18u ? wt[wbase + 2u * SG + lane] : r0;
#if UPSAMPLE
        uint plane = ci * pc.in_h;
        vec3 l0 = vec3(float(x_in[(plane + rows.x) * pc.in_w + cols.x]),
                       float(x_in[(plane + rows.x) * pc.in_w + cols.y]),
                       float(x_in[(plane + rows.x) * pc.in_w + cols.z]));
        vec3 l1 = vec3(float(x_in[(plane + rows.y) * pc.in_w + cols.x]),
                       float(x_in[(plane + rows.y) * pc.in_w + cols.y]),
                       float(x_in[(plane + rows.y) * pc.in_w + cols.z]));
        vec3 l2 = vec3(float(x_in[(plane + rows.z) * pc.in_w + cols.x]),
                       float(x_in[(plane + rows.z) * pc.in_w + cols.y]),
                       float(x_in[(plane + rows.z) * pc.in_w + cols.z]));
        vec4 h0 = row_lerp(l0, ax);
        vec4 h1 = row_lerp(l1, ax);
        vec4 h2 = row_lerp(l2, ax);
        AV4 q0 = window_row(0u, h0, h1, h2, ay, ax);
        AV4 q1 = window_row(1u, h0, h1, h2, ay, ax);
        AV4 q2 = window_row(2u, h0, h1, h2, ay, ax);
        AV4 q3 = window_row(3u, h0, h1, h2, ay, ax);
#else
        uint plane = ci * pc.height;
        vec4 v0 = vec4(float(x_in[(plane + yc.x) * pc.width + xc.x]), float(x_in[(plane + yc.x) * pc.width + xc.y]),
                       float(x_in[(plane + yc.x) * pc.width + xc.z]), float(x_in[(plane + yc.x) * pc.width + xc.w]));
        vec4 v1 = vec4(float(x_in[(plane + yc.y) * pc.width + xc.x]), float(x_in[(plane + yc.y) * pc.width + xc.y]),
                       float(x_in[(plane + yc.y) * pc.width + xc.z]), float(x_in[(plane + yc.y) * pc.width + xc.w]));
        vec4 v2 = vec4(float(x_in[(plane + yc.z) * pc.width + xc.x]), float(x_in[(plane + yc.z) * pc.width + xc.y]),
                       float(x_in[(plane + yc.z) * pc.width + xc.z]), float(x_in[(plane + yc.z) * pc.width + xc.w]));
        vec4 v3 = vec4(float(x_in[(plane + yc.w) * pc.width + xc.x]), float(x_in[(plane + yc.w) * pc.width + xc.y]),
                       float(x_in[(plane + yc.w) * pc.width + xc.z]), float(x_in[(plane + yc.w) * pc.width + xc.w]));
        // Padding is an exact +0 (selects, not multiplies), like the reference's.
        AV4 q0 = AV4(y_in_range.x ? mix(vec4(0.0), v0, x_in_range) : vec4(0.0));
        AV4 q1 = AV4(y_in_range.y ? mix(vec4(0.0), v1, x_in_range) : vec4(0.0));
        AV4 q2 = AV4(y_in_range.z ? mix(vec4(0.0), v2, x_in_range) : vec4(0.0));
        AV4 q3 = AV4(y_in_range.w ? mix(vec4(0.0), v3, x_in_range) : vec4(0.0));
#endif
        TAP(0u, AV4(q0.x, q0.y, q1.x, q1.y))
        TAP(1u, AV4(q0.y, q0.z, q1.y, q1.z))
        TAP(2u, AV4(q0.z, q0.w, q1.z, q1.w))
        TAP(3u, AV4(q1.x, q1.y, q2.x, q2.y))
        TAP(4u, AV4(q1.y, q1.z, q2.y, q2.z))
        TAP(5u, AV4(q1.z, q1.w, q2.z, q2.w))
        TAP(6u, AV4(q2.x, q2.y, q3.x, q3.y))
        TAP(7u, AV4(q2.y, q2.z, q3.y, q3.z))
        TAP(8u, AV4(q2.z, q2.w, q3.z, q3.w))
    }
    if (x0 >= int(pc.width) || y0 >= int(pc.height)) return;
    store_channel(8u * ob + 0u, a0, bx, by, x0, y0);
    store_channel(8u * ob + 1u, a1, bx, by, x0, y0);
    store_channel(8u * ob + 2u, a2, bx, by, x0, y0);
    store_channel(8u * ob + 3u, a3, bx, by, x0, y0);
    store_channel(8u * ob + 4u, a4, bx, by, x0, y0);
    store_channel(8u * ob + 5u, a5, bx, by, x0, y0);
    store_channel(8u * ob + 6u, a6, bx, by, x0, y0);
    store_channel(8u * ob + 7u, a7, bx, by, x0, y0);
}
