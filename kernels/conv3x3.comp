#version 460
// variants: f32=PREC:0
// variants: f32_up=PREC:0,UPSAMPLE:1
// variants: f16=PREC:1
// variants: f16_up=PREC:1,UPSAMPLE:1
// variants: f16a=PREC:2
// variants: f16a_up=PREC:2,UPSAMPLE:1
//
// Fused 3x3 convolution (stride 1, zero padding 1) + bias + ReLU of the LFSN networks, with
// what the paper puts around it fused in:
//   UPSAMPLE=1  the input is the align_corners bilinear x2 upsampling of a half-size tensor,
//               sampled while loading (the decoders' third conv);
//   POOL        the output is also written 2x2-average-pooled (the encoders' second conv);
//   RESIDUAL    a tensor is added after the ReLU, channel o taking channel o mod res_c (skips,
//               tiled repeats, the volume branch's final add);
//   WRITE_OUT   the full-size output is written (off where only the pooled one is read);
//   RELU        off: no ReLU (training's input gradients, src/train, run the transposed
//               convolution through this kernel).
// Precision: PREC=0 f32 storage and arithmetic; PREC=1 f16 storage, f32 arithmetic; PREC=2 f16
// storage and f16 arithmetic. Stored values saturate at +-65504 before the f16 conversion.
//
// Work split: an invocation computes a block of 2 x 4 output pixels for 4 output channels
// (eight vec4 accumulators: per channel its top and bottom row); a workgroup shares one block
// of 4 output channels (gl_WorkGroupID.x). Per input channel an invocation loads its 4 x 6
// input window once (with upsampling: the 3 x 5 half-size neighbourhood it interpolates from)
// and uses it for 9 taps x 8 pixels x 4 channels. The 9 weight vectors of an input channel are
// the same for the whole workgroup; every invocation fetches them itself: on lavapipe a
// subgroupBroadcast is a loop over the lanes and costs more than the fetch (sharing them by
// broadcast was 1.3x slower, `lfsn profile` at 128 x 128), so the block is shaped to use each
// weight vector for 8 pixels.
//
// Accumulation order (the Rust reference, src/net/reference.rs, follows it): per output value,
// acc = bias; for ci, for ky, for kx: acc = acc + w * x, every product and sum rounded (precise:
// no FMA contraction), padding taking part as x = 0.


#ifndef UPSAMPLE
#define UPSAMPLE 0
#endif

#if PREC != 0
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define ST float16_t
#define STORE(v) float16_t(clamp((v), -65504.0, 65504.0))
#else
#define ST float
#define STORE(v) (v)
#endif

#if PREC == 2
#define AT float16_t
#define AV2 f16vec2
#define AV4 f16vec4
#else
#define AT float
#define AV2 vec2
#define AV4 vec4
#endif

// A workgroup is a tile of TILE_W x (local size / TILE_W) blocks, its invocations numbered
// along x only: lavapipe fills a subgroup's lanes along gl_LocalInvocationID.x, so a workgroup
// narrower than the subgroup in x would leave lanes empty.
#include "spec_ids.glsl"
layout(local_size_x_id = SPEC_LOCAL_X, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = SPEC_CONV_TILE_W) const uint TILE_W = 8u;
layout(constant_id = SPEC_CONV_POOL) const bool POOL = false;
layout(constant_id = SPEC_CONV_RESIDUAL) const bool RESIDUAL = false;
layout(constant_id = SPEC_CONV_WRITE_OUT) const bool WRITE_OUT = true;
layout(constant_id = SPEC_CONV_RELU) const bool RELU = true;

// The input and the weights are read as texels (R32F/RGBA32F, or R16F/RGBA16F with f16
// storage, which the fetch widens exactly): on lavapipe a texel fetch is one vector gather, a
// storage-buffer load a loop over the lanes, about 6x slower.
layout(set = 0, binding = 0) uniform samplerBuffer x_in;
// Weights by [output-channel block][input channel][tap ky*3+kx][channel in block], one
// 4-vector per tap.
layout(set = 0, binding = 1) uniform samplerBuffer wt;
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

// Weight vector k (0..8: the 4 channels of tap k) of the current input channel.
#define WEIGHT(k) texelFetch(wt, int(wbase + (k)))
#define X(i) texelFetch(x_in, int(i)).x

// Window rows are a vec4 (columns 0..3) and a vec2 (4, 5); the 4 columns a tap with offset
// kx reads start at kx.
#define SH0(a, b) (a)
#define SH1(a, b) AV4((a).yzw, (b).x)
#define SH2(a, b) AV4((a).zw, (b).xy)

// Tap (ky, kx) for the 4 channels and both rows of the block.
#define TAP(k, XT, XB)                                                               \
    {                                                                                \
        vec4 w = WEIGHT(k);                                                           \
        AV4 xt = (XT);                                                               \
        AV4 xb = (XB);                                                               \
        t0 = t0 + AT(w.x) * xt; b0 = b0 + AT(w.x) * xb;                              \
        t1 = t1 + AT(w.y) * xt; b1 = b1 + AT(w.y) * xb;                              \
        t2 = t2 + AT(w.z) * xt; b2 = b2 + AT(w.z) * xb;                              \
        t3 = t3 + AT(w.w) * xt; b3 = b3 + AT(w.w) * xb;                              \
    }

bvec4 in_range(ivec4 v, int n) {
    return bvec4(uvec4(greaterThanEqual(v, ivec4(0))) & uvec4(lessThan(v, ivec4(n))));
}

bvec2 in_range2(ivec2 v, int n) {
    return bvec2(uvec2(greaterThanEqual(v, ivec2(0))) & uvec2(lessThan(v, ivec2(n))));
}

#if UPSAMPLE
// Upsampling (align_corners): output position p samples source position p * step, between
// source samples lo = floor(p * step) and lo + 1 (clamped) with weight f = p * step - lo.
// Positions 2m - 1 .. 2m + 2 around source sample m have lo in {m - 1, m}.

// The window rows 2b-1 .. 2b+2 of a block of 2 rows starting at 2b: inside the image, whether
// lo is b - 1 (else b), and f.
struct Rows4 {
    bvec4 inside;
    bvec4 first;
    vec4 f;
};

Rows4 rows4(uint b, uint n, float step) {
    Rows4 a;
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

// One window column of a block of 4 columns starting at 4b: inside the image, lo relative to
// the first of the 5 source columns 2b-1 .. 2b+3 (0..3), and f.
void column(int p, uint b, uint n, float step, out bool inside, out uint off, out float f) {
    inside = p >= 0 && p < int(n);
    precise float s = float(max(p, 0)) * step;
    uint lo = uint(s);
    precise float fr = s - float(lo);
    off = lo + 1u - 2u * b;
    f = fr;
}

float pick5(vec4 r, float r4, uint o) {
    return o == 0u ? r.x : (o == 1u ? r.y : (o == 2u ? r.z : (o == 3u ? r.w : r4)));
}

// a + f * (b - a) of one source row at a window column.
float hlerp(vec4 r, float r4, uint o, float f) {
    float a = pick5(r, r4, o);
    float b = pick5(r, r4, o + 1u);
    precise float v = a + f * (b - a);
    return v;
}
#endif

// ReLU, residual, stores and pooling of one channel's 2 x 4 block.
void store_channel(uint oc, AV4 top, AV4 bottom, uint bx, uint by, int x0, int y0) {
    uint h = pc.height;
    uint w = pc.width;
    precise float v[8];
    for (uint p = 0u; p < 8u; ++p) {
        uint y = uint(y0) + (p >> 2u);
        uint x = uint(x0) + (p & 3u);
        float a = float(p < 4u ? top[p & 3u] : bottom[p & 3u]);
        v[p] = RELU ? (a > 0.0 ? a : 0.0) : a;
        bool inside = y < h && x < w;
        if (RESIDUAL && inside) {
            v[p] = v[p] + float(res[((oc % pc.res_c) * h + y) * w + x]);
        }
        if (WRITE_OUT && inside) {
            y_out[(oc * h + y) * w + x] = STORE(v[p]);
        }
    }
    if (POOL && uint(y0) + 1u < h) {
        for (uint s = 0u; s < 2u; ++s) {
            if (uint(x0) + 2u * s + 1u < w) {
                precise float pooled = ((v[2u * s] + v[2u * s + 1u]) + (v[4u + 2u * s] + v[5u + 2u * s])) * 0.25;
                y_pool[(oc * (h / 2u) + by) * (w / 2u) + 2u * bx + s] = STORE(pooled);
            }
        }
    }
}

void main() {
    // Workgroups run in order of gl_WorkGroupID.x first: making it the channel block keeps
    // consecutive workgroups on the same input tile, which then stays in the CPU's caches.
    uint ob = gl_WorkGroupID.x;
    uint bx = gl_WorkGroupID.y * TILE_W + gl_LocalInvocationID.x % TILE_W;
    uint by = gl_WorkGroupID.z * (gl_WorkGroupSize.x / TILE_W) + gl_LocalInvocationID.x / TILE_W;
    int x0 = int(4u * bx);
    int y0 = int(2u * by);

    // Accumulators: channel j's top row in t_j, its bottom row in b_j (4 pixels each).
    precise AV4 t0 = AV4(AT(bias[4u * ob + 0u]));
    precise AV4 t1 = AV4(AT(bias[4u * ob + 1u]));
    precise AV4 t2 = AV4(AT(bias[4u * ob + 2u]));
    precise AV4 t3 = AV4(AT(bias[4u * ob + 3u]));
    precise AV4 b0 = t0;
    precise AV4 b1 = t1;
    precise AV4 b2 = t2;
    precise AV4 b3 = t3;

#if UPSAMPLE
    Rows4 ay = rows4(by, pc.height, pc.up_sy);
    uvec3 rows = uvec3(clamp(ivec3(int(by) - 1, int(by), int(by) + 1), 0, int(pc.in_h) - 1));
    // The 5 source columns 2b-1 .. 2b+3, clamped (a clamped one is only read where the
    // reference clamps too).
    ivec4 sc = clamp(ivec4(2 * int(bx) - 1, 2 * int(bx), 2 * int(bx) + 1, 2 * int(bx) + 2), 0, int(pc.in_w) - 1);
    uint sc4 = uint(clamp(2 * int(bx) + 3, 0, int(pc.in_w) - 1));
    uvec4 scu = uvec4(sc);
    bool in0, in1, in2, in3, in4, in5;
    uint o0, o1, o2, o3, o4, o5;
    float f0, f1, f2, f3, f4, f5;
    column(x0 - 1, bx, pc.width, pc.up_sx, in0, o0, f0);
    column(x0, bx, pc.width, pc.up_sx, in1, o1, f1);
    column(x0 + 1, bx, pc.width, pc.up_sx, in2, o2, f2);
    column(x0 + 2, bx, pc.width, pc.up_sx, in3, o3, f3);
    column(x0 + 3, bx, pc.width, pc.up_sx, in4, o4, f4);
    column(x0 + 4, bx, pc.width, pc.up_sx, in5, o5, f5);
    bvec4 cin_a = bvec4(in0, in1, in2, in3);
    bvec2 cin_b = bvec2(in4, in5);
#else
    // Window columns 4b-1 .. 4b+4 and rows 2b-1 .. 2b+2, clamped, and which are padding.
    ivec4 xa = ivec4(x0 - 1, x0, x0 + 1, x0 + 2);
    ivec2 xb = ivec2(x0 + 3, x0 + 4);
    ivec4 ys = ivec4(y0 - 1, y0, y0 + 1, y0 + 2);
    bvec4 xa_in = in_range(xa, int(pc.width));
    bvec2 xb_in = in_range2(xb, int(pc.width));
    bvec4 y_in = in_range(ys, int(pc.height));
    uvec4 xac = uvec4(clamp(xa, ivec4(0), ivec4(int(pc.width) - 1)));
    uvec2 xbc = uvec2(clamp(xb, ivec2(0), ivec2(int(pc.width) - 1)));
    uvec4 yc = uvec4(clamp(ys, ivec4(0), ivec4(int(pc.height) - 1)));
#endif

    for (uint ci = 0u; ci < pc.cin; ++ci) {
        uint wbase = (ob * pc.cin + ci) * 9u;
#if UPSAMPLE
        uint plane = ci * pc.in_h;
#define SRC_ROW(r, R, E)                                                                  \
        vec4 R = vec4(X((plane + rows[r]) * pc.in_w + scu.x),                   \
                      X((plane + rows[r]) * pc.in_w + scu.y),                   \
                      X((plane + rows[r]) * pc.in_w + scu.z),                   \
                      X((plane + rows[r]) * pc.in_w + scu.w));                  \
        float E = X((plane + rows[r]) * pc.in_w + sc4);
        SRC_ROW(0, s0, e0)
        SRC_ROW(1, s1, e1)
        SRC_ROW(2, s2, e2)
#define HROW(R, E, HA, HB)                                                                \
        vec4 HA = vec4(hlerp(R, E, o0, f0), hlerp(R, E, o1, f1), hlerp(R, E, o2, f2),      \
                       hlerp(R, E, o3, f3));                                               \
        vec2 HB = vec2(hlerp(R, E, o4, f4), hlerp(R, E, o5, f5));
        HROW(s0, e0, h0a, h0b)
        HROW(s1, e1, h1a, h1b)
        HROW(s2, e2, h2a, h2b)
        // Window row d: the vertical interpolation of the two source rows it uses; padding
        // is an exact +0 (selects, not multiplies), like the reference's.
#define VROW(d, QA, QB)                                                                   \
        AV4 QA;                                                                           \
        AV2 QB;                                                                           \
        {                                                                                 \
            vec4 ta = ay.first[d] ? h0a : h1a;                                            \
            vec4 ba = ay.first[d] ? h1a : h2a;                                            \
            vec2 tb = ay.first[d] ? h0b : h1b;                                            \
            vec2 bb = ay.first[d] ? h1b : h2b;                                            \
            precise vec4 va = ta + ay.f[d] * (ba - ta);                                   \
            precise vec2 vb = tb + ay.f[d] * (bb - tb);                                   \
            QA = AV4(ay.inside[d] ? mix(vec4(0.0), va, cin_a) : vec4(0.0));               \
            QB = AV2(ay.inside[d] ? mix(vec2(0.0), vb, cin_b) : vec2(0.0));               \
        }
        VROW(0, q0a, q0b)
        VROW(1, q1a, q1b)
        VROW(2, q2a, q2b)
        VROW(3, q3a, q3b)
#else
        uint plane = ci * pc.height;
#define WROW(r, QA, QB)                                                                   \
        AV4 QA;                                                                           \
        AV2 QB;                                                                           \
        {                                                                                 \
            uint row = (plane + yc[r]) * pc.width;                                        \
            vec4 va = vec4(X(row + xac.x), X(row + xac.y),            \
                           X(row + xac.z), X(row + xac.w));           \
            vec2 vb = vec2(X(row + xbc.x), X(row + xbc.y));           \
            QA = AV4(y_in[r] ? mix(vec4(0.0), va, xa_in) : vec4(0.0));                    \
            QB = AV2(y_in[r] ? mix(vec2(0.0), vb, xb_in) : vec2(0.0));                    \
        }
        // Padding is an exact +0 (selects, not multiplies), like the reference's.
        WROW(0, q0a, q0b)
        WROW(1, q1a, q1b)
        WROW(2, q2a, q2b)
        WROW(3, q3a, q3b)
#endif
        TAP(0u, SH0(q0a, q0b), SH0(q1a, q1b))
        TAP(1u, SH1(q0a, q0b), SH1(q1a, q1b))
        TAP(2u, SH2(q0a, q0b), SH2(q1a, q1b))
        TAP(3u, SH0(q1a, q1b), SH0(q2a, q2b))
        TAP(4u, SH1(q1a, q1b), SH1(q2a, q2b))
        TAP(5u, SH2(q1a, q1b), SH2(q2a, q2b))
        TAP(6u, SH0(q2a, q2b), SH0(q3a, q3b))
        TAP(7u, SH1(q2a, q2b), SH1(q3a, q3b))
        TAP(8u, SH2(q2a, q2b), SH2(q3a, q3b))
    }
    if (x0 >= int(pc.width) || y0 >= int(pc.height)) return;
    store_channel(4u * ob + 0u, t0, b0, bx, by, x0, y0);
    store_channel(4u * ob + 1u, t1, b1, bx, by, x0, y0);
    store_channel(4u * ob + 2u, t2, b2, bx, by, x0, y0);
    store_channel(4u * ob + 3u, t3, b3, bx, by, x0, y0);
}
