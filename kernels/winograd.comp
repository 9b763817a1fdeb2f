#version 460
// variants: in=STAGE:0
// variants: in_up=STAGE:0,UPSAMPLE:1
// variants: in_c1=STAGE:0,LANE_CHANNELS:1
// variants: in_up_c1=STAGE:0,UPSAMPLE:1,LANE_CHANNELS:1
// variants: gemm_t4c16k=STAGE:1,COLS:4,CO:16,SHUF:1,VEC4:1,KINNER:1
// variants: out_f32=STAGE:2,PREC:0
// variants: out_f16=STAGE:2,PREC:1
// Blockings only benches/gemm.rs compares (cargo feature bench-kernels):
// bench-variants: gemm_t4c8=STAGE:1,COLS:4,CO:8
// bench-variants: gemm_t4c8f=STAGE:1,COLS:4,CO:8,UFETCH:1
// bench-variants: gemm_t2c16f=STAGE:1,COLS:2,CO:16,UFETCH:1
// bench-variants: gemm_t4c4f=STAGE:1,COLS:4,CO:4,UFETCH:1
// bench-variants: gemm_t4c8v=STAGE:1,COLS:4,CO:8,UFETCH:1,VEC4:1
// bench-variants: gemm_t4c16v=STAGE:1,COLS:4,CO:16,UFETCH:1,VEC4:1
// bench-variants: gemm_t8c8v=STAGE:1,COLS:8,CO:8,UFETCH:1,VEC4:1
// bench-variants: gemm_t8c8s=STAGE:1,COLS:8,CO:8,SHUF:1,VEC4:1
// bench-variants: gemm_t4c16s=STAGE:1,COLS:4,CO:16,SHUF:1,VEC4:1
// bench-variants: gemm_t4c32s=STAGE:1,COLS:4,CO:32,SHUF:1,VEC4:1
// bench-variants: gemm_t8c16s=STAGE:1,COLS:8,CO:16,SHUF:1,VEC4:1
// bench-variants: gemm_t4c8s=STAGE:1,COLS:4,CO:8,SHUF:1,VEC4:1
// bench-variants: gemm_t8c4v=STAGE:1,COLS:8,CO:4,UFETCH:1,VEC4:1
// bench-variants: gemm_t16c4v=STAGE:1,COLS:16,CO:4,UFETCH:1,VEC4:1
// bench-variants: gemm_t16c8v=STAGE:1,COLS:16,CO:8,UFETCH:1,VEC4:1
// bench-variants: gemm_t4c32k=STAGE:1,COLS:4,CO:32,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t8c16k=STAGE:1,COLS:8,CO:16,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t8c8k=STAGE:1,COLS:8,CO:8,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t4c8k=STAGE:1,COLS:4,CO:8,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t8c4k=STAGE:1,COLS:8,CO:4,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t16c4k=STAGE:1,COLS:16,CO:4,SHUF:1,VEC4:1,KINNER:1
// bench-variants: gemm_t16c8k=STAGE:1,COLS:16,CO:8,SHUF:1,VEC4:1,KINNER:1
//
// Winograd F(4x4, 3x3) for the wide layers of the LFSN networks (src/net/winograd.rs chooses
// them): the same fused conv3x3 + bias + ReLU (+ pooling, residual, upsampled input) as
// conv3x3.comp with 36 multiplies per 16 outputs and input channel instead of 144, in three
// dispatches over 4 x 4 output tiles t (numbered row by row, T of them, padded to Tp columns):
//   STAGE 0  input transform: V[xi][ci][t] = (B^T d B)[xi] of the tile's 6 x 6 input window d
//            (zero padding; with UPSAMPLE the window is sampled from the half-size tensor),
//            stored in blocks of 8 channels x 32 columns (v_index);
//   STAGE 1  batched GEMM: M[xi][co][t] = sum over ci of U[xi][co][ci] * V[xi][ci][t], with
//            U = G g G^T the weights' transform (computed once on the host);
//   STAGE 2  output transform: y = A^T M A + bias, ReLU, residual, stores and 2x2 pooling.
// V and M stay f32 at every precision. With f16 storage the input is read through an RGBA16F
// view (the fetch widens exactly; the host picks the view, so STAGE 0 has no f16 variant) and
// PREC=1 writes the output as f16, saturating at +-65504 like conv3x3.comp. f16 arithmetic
// does not use this path.
//
// Arithmetic order (src/net/winograd.rs follows it for the reference): every product and sum
// rounded (precise), the 1-D transforms as written in bt6() and at4(), applied first down the
// columns and then along the rows; the GEMM sums ci upwards from 0.

#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_EXT_control_flow_attributes : require

#ifndef UPSAMPLE
#define UPSAMPLE 0
#endif
#ifndef LANE_CHANNELS
#define LANE_CHANNELS 2
#endif
#ifndef UFETCH
#define UFETCH 0
#endif
#ifndef PREC
#define PREC 0
#endif
#ifndef VEC4
#define VEC4 0
#endif
#ifndef SHUF
#define SHUF 0
#endif
#ifndef KINNER
#define KINNER 0
#endif
#if SHUF
#extension GL_KHR_shader_subgroup_shuffle : require
#endif

#if PREC != 0
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define STORE4(v) f16vec4(clamp((v), -65504.0, 65504.0))
#endif

#include "spec_ids.glsl"

#if STAGE == 1
// The GEMM's workgroup width: 64, or 16 for small layers (src/net/winograd.rs gemm_lanes).
layout(local_size_x_id = SPEC_WINOGRAD_GEMM_LANES, local_size_y = 1, local_size_z = 1) in;
#elif STAGE == 0
// 8 quads x 8 input channels, LANE_CHANNELS of them a lane.
layout(local_size_x = 64 / LANE_CHANNELS, local_size_y = 1, local_size_z = 1) in;
#else
layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;
#endif

#include "winograd_common.glsl"

#if STAGE == 0
// An invocation transforms 4 adjacent tiles of a row (the quad tx0 .. tx0 + 3 of tile row ty):
// the input comes through a 4-vector view (RGBA32F, or RGBA16F with f16 storage), so the quad's
// 6 x 18 window takes 36 fetches instead of 4 x 36 single pixels, and V is stored the quad's 4
// tiles in 2 channels at a time, one u64vec4 (8 x fewer stores: a store is a loop over the
// lanes on lavapipe, its cost per lane and component; benches/stores.rs). Every value is
// computed as a tile alone would compute it.
// The input (x_in), V and fetch4: include/winograd_common.glsl.

// B^T applied to 6 values.
void bt6(in float d[6], out float r[6]) {
    precise float r0 = (4.0 * d[0] - 5.0 * d[2]) + d[4];
    precise float r1 = (d[3] + d[4]) - 4.0 * (d[1] + d[2]);
    precise float r2 = (d[4] - d[3]) + 4.0 * (d[1] - d[2]);
    precise float r3 = (d[4] - d[2]) + 2.0 * (d[3] - d[1]);
    precise float r4 = (d[4] - d[2]) - 2.0 * (d[3] - d[1]);
    precise float r5 = (4.0 * d[1] - 5.0 * d[3]) + d[5];
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3; r[4] = r4; r[5] = r5;
}

#if UPSAMPLE
// align_corners: output position p samples source position s = p * step, between lo =
// floor(s) and hi = min(lo + 1, n - 1) with fraction s - lo. The 6 window positions 4b - 1 ..
// 4b + 4 of tile b read only the 4 source samples 2b - 1 .. 2b + 2 (step < 1/2): per window
// position, lo and hi as offsets 0..3 into them, the fraction, and whether it is inside.
struct Taps {
    uint lo[6];
    uint hi[6];
    float f[6];
    bool inside[6];
};

Taps taps(uint b, uint n_out, uint n_in, float step) {
    Taps a;
    for (int k = 0; k < 6; ++k) {
        int p = int(4u * b) - 1 + k;
        a.inside[k] = p >= 0 && p < int(n_out);
        precise float s = float(max(p, 0)) * step;
        int lo = int(s);
        precise float f = s - float(lo);
        a.f[k] = f;
        a.lo[k] = uint(lo - (2 * int(b) - 1));
        a.hi[k] = uint(min(lo + 1, int(n_in) - 1) - (2 * int(b) - 1));
    }
    return a;
}

float pick4(vec4 v, uint o) {
    return o == 0u ? v.x : (o == 1u ? v.y : (o == 2u ? v.z : v.w));
}

// The quad's source: rows 2 ty - 1 .. 2 ty + 2 (clamped), 16 pixels each from column 2 tx0 - 4
// (4 groups), which hold every patch of the quad's tiles.
void load_source(uint ci, uint ty, uint tx0, out vec4 src[16]) {
    uint plane = ci * pc.in_h;
    int groups = int(pc.in_w / 4u);
    [[unroll]] for (int r = 0; r < 4; ++r) {
        int row = clamp(2 * int(ty) - 1 + r, 0, int(pc.in_h) - 1);
        [[unroll]] for (int g = 0; g < 4; ++g) {
            src[4 * r + g] = fetch4(plane, row, int(tx0 / 2u) - 1 + g, groups);
        }
    }
}

// Row r of tile tx0 + q's 4 x 4 source patch, columns 2 tx - 1 .. 2 tx + 2 clamped to the image:
// pixels 2 q + 3 .. 2 q + 6 of the quad's source row, but for the clamps at the image's first
// column (the first tile of the first quad) and its last (the last tile of the last quad).
vec4 patch_row(vec4 src[16], int r, int q, uint tx0) {
    int k0 = 2 * q + 3;
    vec4 p = vec4(src[4 * r + k0 / 4][k0 % 4], src[4 * r + (k0 + 1) / 4][(k0 + 1) % 4],
                  src[4 * r + (k0 + 2) / 4][(k0 + 2) % 4], src[4 * r + (k0 + 3) / 4][(k0 + 3) % 4]);
    if (q == 0 && tx0 == 0u) p.x = src[4 * r + 1].x;
    if (q == 3 && 2u * tx0 + 8u >= pc.in_w) p.w = src[4 * r + 2].w;
    return p;
}

// Tile tx = tx0 + q's 6 x 6 input window at the convolution's size: each patch row interpolated
// at the 6 window columns, then each window row between its two patch rows: top = a + fx * (b -
// a), bottom likewise, top + fy * (bottom - top), the reference's order; zero outside the image.
void load_window(vec4 src[16], uint ty, uint tx0, int q, out float d[36]) {
    uint tx = tx0 + uint(q);
    Taps ry = taps(ty, pc.height, pc.in_h, pc.up_sy);
    Taps rx = taps(tx, pc.width, pc.in_w, pc.up_sx);
    float h[24];
    for (int r = 0; r < 4; ++r) {
        vec4 p = patch_row(src, r, q, tx0);
        for (int j = 0; j < 6; ++j) {
            float a = pick4(p, rx.lo[j]);
            float b = pick4(p, rx.hi[j]);
            precise float v = a + rx.f[j] * (b - a);
            h[6 * r + j] = v;
        }
    }
    for (int i = 0; i < 6; ++i) {
        for (int j = 0; j < 6; ++j) {
            vec4 col = vec4(h[j], h[6 + j], h[12 + j], h[18 + j]);
            float top = pick4(col, ry.lo[i]);
            float bottom = pick4(col, ry.hi[i]);
            precise float v = top + ry.f[i] * (bottom - top);
            d[6 * i + j] = ry.inside[i] && rx.inside[j] ? v : 0.0;
        }
    }
}
#else
// The quad's 6 x 18 input window, rows 4 ty - 1 .., columns 4 tx0 - 1 .., zero outside the
// image: per row the 6 groups from pixel 4 tx0 - 4.
void load_block(uint ci, uint ty, uint tx0, out float blk[108]) {
    uint plane = ci * pc.height;
    int groups = int(pc.width / 4u);
    [[unroll]] for (int i = 0; i < 6; ++i) {
        int y = int(4u * ty) - 1 + i;
        bool yin = y >= 0 && y < int(pc.height);
        int yc = clamp(y, 0, int(pc.height) - 1);
        [[unroll]] for (int g = 0; g < 6; ++g) {
            vec4 p = fetch4(plane, yc, int(tx0) - 1 + g, groups);
            [[unroll]] for (int e = 0; e < 4; ++e) {
                int c = 4 * g + e - 3;
                int x = int(4u * tx0) - 1 + c;
                if (c >= 0 && c < 18) {
                    blk[18 * i + c] = yin && x >= 0 && x < int(pc.width) ? p[e] : 0.0;
                }
            }
        }
    }
}
#endif

// V of channel ci for the quad from tile tx0 of tile row ty, a 4-vector of the 4 tiles per
// position.
void transform_quad(uint ci, uint ty, uint tx0, out vec4 v[36]) {
#if UPSAMPLE
    vec4 src[16];
    load_source(ci, ty, tx0, src);
#else
    float blk[108];
    load_block(ci, ty, tx0, blk);
#endif
    [[unroll]] for (int q = 0; q < 4; ++q) {
        float d[36];
#if UPSAMPLE
        load_window(src, ty, tx0, q, d);
#else
        [[unroll]] for (int i = 0; i < 6; ++i) {
            [[unroll]] for (int j = 0; j < 6; ++j) d[6 * i + j] = blk[18 * i + 4 * q + j];
        }
#endif
        // Down the columns, then along the rows (plain loops: glslang's [[unroll]] here loses
        // the transforms' precise, and LLVM then fuses multiply-adds).
        float col[6];
        float r[6];
        for (int j = 0; j < 6; ++j) {
            for (int i = 0; i < 6; ++i) col[i] = d[6 * i + j];
            bt6(col, r);
            for (int i = 0; i < 6; ++i) d[6 * i + j] = r[i];
        }
        for (int i = 0; i < 6; ++i) {
            for (int j = 0; j < 6; ++j) col[j] = d[6 * i + j];
            bt6(col, r);
            for (int j = 0; j < 6; ++j) v[6 * i + j][q] = r[j];
        }
    }
}

void main() {
    // A workgroup: one 32-column block of V (8 quads, x) x 8 input channels (y), so that its
    // stores at each position fill 8 x 32 consecutive values of V's layout (v_index), and the
    // next workgroup the 8 x 32 after them. With LANE_CHANNELS = 2 a lane transforms its quad
    // in two channels and stores both at once (store_v), with 1 in one channel (half the live
    // values).
    uint t0 = 32u * gl_WorkGroupID.x + 4u * (gl_LocalInvocationID.x % 8u);
    uint ci = 8u * gl_WorkGroupID.y + LANE_CHANNELS * (gl_LocalInvocationID.x / 8u);
    uint tw = pc.width / 4u;
    // Both channels under one branch, written out: a loop over the lane's channels indexing an
    // array by channel, or a branch per channel, made the upsampling transform 10% slower
    // (lavapipe runs a divergent branch's stores masked, and writes a dynamically indexed local
    // array lane by lane).
    vec4 a[36];
#if LANE_CHANNELS == 2
    vec4 b[36];
#endif
    if (t0 < tw * (pc.height / 4u)) {
        transform_quad(ci, t0 / tw, t0 % tw, a);
#if LANE_CHANNELS == 2
        transform_quad(ci + 1u, t0 / tw, t0 % tw, b);
#endif
    } else {
        // Padding columns of the GEMM: zeros.
        [[unroll]] for (int k = 0; k < 36; ++k) {
            a[k] = vec4(0.0);
#if LANE_CHANNELS == 2
            b[k] = vec4(0.0);
#endif
        }
    }
#if LANE_CHANNELS == 2
    [[unroll]] for (uint k = 0u; k < 36u; ++k) store_v(k, ci, t0, a[k], b[k]);
#else
    [[unroll]] for (uint k = 0u; k < 36u; ++k) store_v(k, ci, t0, a[k]);
#endif
}
#endif

#if STAGE == 1
// An invocation holds COLS columns t (64 apart) x CO output channels as accumulators; per input
// channel it fetches its COLS values of V and the CO values of U (the same for the whole
// subgroup). Workgroups: x the block of CO output channels (fastest, so consecutive workgroups
// read the same V columns while they are in cache), y the group of (workgroup width) x COLS
// columns, z the
// position xi. UFETCH=0 shares U the way conv3x3.comp shares its weights instead: per 8 input
// channels each lane fetches one 4-vector and subgroupBroadcast hands them round. On lavapipe
// that is 1.6x slower (a broadcast is a loop over the lanes there, a fetch one gather; the
// multiply-adds cost little beside either). SHUF shares U the same way through subgroupShuffle,
// which lavapipe runs without that loop: per 8 input channels CO / 4 fetches, then a shuffle per
// value. KINNER (with SHUF) reorders the 8 channels' work accumulator by accumulator: V of the
// 8 channels first, then per 4 output channels their 8 shuffled weights, then per accumulator
// its 8 updates in a row. The sums are the same (ci upwards per accumulator); but where the
// channel-major order keeps all COLS x CO accumulators live at every step (64 spill out of 16
// AVX2 registers: a load and a store per multiply-add), this one keeps one accumulator's 4
// lanes in registers for 8 steps and reads the weights and V from the stack as operands.
// benches/gemm.rs compares the blockings (docs/perf/2026-12-16-network-tuning.md has the
// numbers); the engine runs gemm_t4c16k: per input channel one V fetch and 16 shuffled weights
// for 64 multiply-adds, the fastest on lavapipe, in workgroups of 64 lanes down to 8 so that a
// small layer's tiles fill them; it needs subgroups of at least 8 lanes (lanes 8 and up fetch
// what nobody reads). Reading U from a uniform block does not help: lavapipe 22.3 loads it
// with one scalar load and a broadcast only at compile-time offsets, and the fully unrolled
// input-channel loop needs spills.
// VEC4 (COLS a multiple of 4): a lane's columns are adjacent, so one fetch through an RGBA32F
// view of V brings 4 and one vec4 store per output channel writes 4 of M (a store is a loop over
// the lanes on lavapipe, a fetch one gather): with COLS = 4 1 V fetch per input channel instead
// of 4, and a quarter of the stores. The sums are the same (ci upwards from 0 per column), so is
// the reference.
layout(set = 0, binding = 0) uniform samplerBuffer v_in;  // v_index (VEC4: 4-vectors of t)
layout(set = 0, binding = 1) uniform samplerBuffer u_in;  // [xi][co / 4][ci], 4-vectors
#if VEC4
layout(std430, set = 0, binding = 2) writeonly buffer M { u64vec4 m_out[]; };
#else
layout(std430, set = 0, binding = 2) writeonly buffer M { float m_out[]; };
#endif

void main() {
    uint cb = gl_WorkGroupID.x;
    uint xi = gl_WorkGroupID.z;
#if VEC4
    uint t0 = (gl_WorkGroupID.y * gl_WorkGroupSize.x + gl_LocalInvocationID.x) * COLS;
#else
    uint t0 = gl_WorkGroupID.y * gl_WorkGroupSize.x * COLS + gl_LocalInvocationID.x;
#endif
    precise vec4 acc[COLS][CO / 4];
    [[unroll]] for (int i = 0; i < COLS; ++i) {
        [[unroll]] for (int j = 0; j < CO / 4; ++j) acc[i][j] = vec4(0.0);
    }
    uint ubase = (xi * (pc.cout / 4u) + (CO / 4) * cb) * pc.cin;
    // V of channel ci0 + k (ci0 a multiple of 8) for a lane's (adjacent, VEC4) columns:
    // 4-vector i from texel (vbase + ci0 / 8 * vstep + 64 (k / 2) + 4 (k % 2)) / 4 + 2 i
    // (v_index, incrementally).
    uint vbase = v_index(xi, 0u, t0);
    uint vstep = pc.tiles_p * 8u;
#define FETCH_V4(ci0, k, i) texelFetch(v_in, int((vbase + (ci0) / 8u * vstep + 64u * ((k) / 2u) + 4u * ((k) % 2u)) / 4u) + 2 * (i))
    for (uint ci0 = 0u; ci0 < pc.cin; ci0 += 8u) {
#if !UFETCH
        // Lanes 8 and up (subgroups wider than 8) fetch what nobody reads: harmless.
        vec4 a[CO / 4];
        [[unroll]] for (int j = 0; j < CO / 4; ++j) {
            a[j] = texelFetch(u_in, int(ubase + j * pc.cin + ci0 + gl_SubgroupInvocationID));
        }
#endif
#if KINNER
        float bk[8][COLS];
        [[unroll]] for (uint k = 0u; k < 8u; ++k) {
            [[unroll]] for (int i = 0; i < COLS / 4; ++i) {
                vec4 b4 = FETCH_V4(ci0, k, i);
                bk[k][4 * i] = b4.x;
                bk[k][4 * i + 1] = b4.y;
                bk[k][4 * i + 2] = b4.z;
                bk[k][4 * i + 3] = b4.w;
            }
        }
        [[unroll]] for (int j = 0; j < CO / 4; ++j) {
            vec4 w[8];
            [[unroll]] for (uint k = 0u; k < 8u; ++k) w[k] = subgroupShuffle(a[j], k);
            [[unroll]] for (int i = 0; i < COLS; ++i) {
                [[unroll]] for (uint k = 0u; k < 8u; ++k) acc[i][j] = acc[i][j] + w[k] * bk[k][i];
            }
        }
#else
        [[unroll]] for (uint k = 0u; k < 8u; ++k) {
            float b[COLS];
#if VEC4
            [[unroll]] for (int i = 0; i < COLS / 4; ++i) {
                vec4 b4 = FETCH_V4(ci0, k, i);
                b[4 * i] = b4.x;
                b[4 * i + 1] = b4.y;
                b[4 * i + 2] = b4.z;
                b[4 * i + 3] = b4.w;
            }
#else
            [[unroll]] for (int i = 0; i < COLS; ++i) {
                b[i] = texelFetch(v_in, int(v_index(xi, ci0 + k, t0 + gl_WorkGroupSize.x * i))).x;
            }
#endif
            [[unroll]] for (int j = 0; j < CO / 4; ++j) {
#if UFETCH
                vec4 w = texelFetch(u_in, int(ubase + j * pc.cin + ci0 + k));
#elif SHUF
                vec4 w = subgroupShuffle(a[j], k);
#else
                vec4 w = subgroupBroadcast(a[j], k);
#endif
                [[unroll]] for (int i = 0; i < COLS; ++i) acc[i][j] = acc[i][j] + w * b[i];
            }
        }
#endif
    }
#if VEC4
    // Per pair of output channels and 4 columns one u64vec4 (m_index).
#define ACC4(i, q) vec4(acc[4 * (i)][(q) / 4u][(q) % 4u], acc[4 * (i) + 1][(q) / 4u][(q) % 4u], \
                        acc[4 * (i) + 2][(q) / 4u][(q) % 4u], acc[4 * (i) + 3][(q) / 4u][(q) % 4u])
    [[unroll]] for (uint q = 0u; q < CO; q += 2u) {
        uint co = CO * cb + q;
        [[unroll]] for (int i = 0; i < COLS / 4; ++i) {
            m_out[m_index(xi, co, t0 + 4u * uint(i)) / 8u] = pack8(ACC4(i, q), ACC4(i, q + 1u));
        }
    }
#else
    [[unroll]] for (int i = 0; i < COLS; ++i) {
        [[unroll]] for (uint q = 0u; q < CO; ++q) {
            uint co = CO * cb + q;
            m_out[m_index(xi, co, t0 + gl_WorkGroupSize.x * i)] = acc[i][q / 4u][q % 4u];
        }
    }
#endif
}
#endif

#if STAGE == 2
layout(constant_id = SPEC_WINOGRAD_POOL) const bool POOL = false;
layout(constant_id = SPEC_WINOGRAD_RESIDUAL) const bool RESIDUAL = false;
layout(constant_id = SPEC_WINOGRAD_WRITE_OUT) const bool WRITE_OUT = true;
layout(constant_id = SPEC_WINOGRAD_RELU) const bool RELU = true;

// An invocation does 4 adjacent tiles: M fetched through an RGBA32F view (4 tiles a texel), the
// outputs stored a row of the 4 tiles at a time, the pooled outputs a pooled row of the 4 tiles
// at a time, the residual fetched through a 4-vector view (RGBA32F, or RGBA16F with
// f16 storage), the bias loaded once: on lavapipe a storage-buffer load or store is a loop over
// the lanes, a texel fetch one gather.
layout(set = 0, binding = 0) uniform samplerBuffer m_in;  // m_index, 4-vectors of t
layout(std430, set = 0, binding = 1) readonly buffer Bias { float bias[]; };
// A row of the 4 tiles (16 pixels) and a pooled row (8 pixels) go out in u64vec4 stores (f32: 2
// and 1, f16: 1 and a u64vec2), as store_v's do.
layout(std430, set = 0, binding = 2) writeonly buffer Out { u64vec4 y_out[]; };
#if PREC != 0
layout(std430, set = 0, binding = 3) writeonly buffer Pooled { u64vec2 y_pool[]; };
#else
layout(std430, set = 0, binding = 3) writeonly buffer Pooled { u64vec4 y_pool[]; };
#endif
layout(set = 0, binding = 4) uniform samplerBuffer res_in;  // 4-vectors of pixels

#if PREC != 0
// A 4-vector stored as f16 (STORE4), as the bits of one 64-bit word.
uint64_t bits16(vec4 v) {
    f16vec4 h = STORE4(v);
    return packUint2x32(uvec2(packFloat2x16(h.xy), packFloat2x16(h.zw)));
}
#endif

// Pixels 16 e .. 16 e + 15 of the output (16 e: the first of a quad's row) from 4 4-vectors.
void store_row(uint e, vec4 r0, vec4 r1, vec4 r2, vec4 r3) {
#if PREC != 0
    y_out[e] = u64vec4(bits16(r0), bits16(r1), bits16(r2), bits16(r3));
#else
    y_out[2u * e] = pack8(r0, r1);
    y_out[2u * e + 1u] = pack8(r2, r3);
#endif
}

// Pixels 8 e .. 8 e + 7 of the pooled output from 2 4-vectors.
void store_pooled(uint e, vec4 p0, vec4 p1) {
#if PREC != 0
    y_pool[e] = u64vec2(bits16(p0), bits16(p1));
#else
    y_pool[e] = pack8(p0, p1);
#endif
}

// A^T applied to 6 values.
void at4(in float m[6], out float r[4]) {
    precise float s12 = m[1] + m[2];
    precise float d12 = m[1] - m[2];
    precise float s34 = m[3] + m[4];
    precise float d34 = m[3] - m[4];
    precise float r0 = (m[0] + s12) + s34;
    precise float r1 = d12 + 2.0 * d34;
    precise float r2 = s12 + 4.0 * s34;
    precise float r3 = (d12 + 8.0 * d34) + m[5];
    r[0] = r0; r[1] = r1; r[2] = r2; r[3] = r3;
}

void main() {
    // Workgroups: x the group of columns x 2 + co % 2, y co / 2, so that the two channels of a
    // pair, whose M lies in the same lines (m_index), follow each other.
    uint t0 = 4u * ((gl_WorkGroupID.x / 2u) * gl_WorkGroupSize.x + gl_LocalInvocationID.x);
    uint co = 2u * gl_WorkGroupID.y + gl_WorkGroupID.x % 2u;
    uint tw = pc.width / 4u;
    uint tiles = tw * (pc.height / 4u);
    if (t0 >= tiles) return;
    float b = bias[co];
    vec4 m4[36];
    // Unrolled: left a loop (too long for NIR to unroll), m4[k] is a dynamically indexed local
    // array, which lavapipe writes lane by lane (a masked scalar store per lane and component):
    // that took half this stage's time.
    [[unroll]] for (uint k = 0u; k < 36u; ++k) {
        m4[k] = texelFetch(m_in, int(m_index(k, co, t0) / 4u));
    }
    uint h = pc.height;
    uint w = pc.width;
    uint y0 = 4u * (t0 / tw);
    uint x0 = 4u * (t0 % tw);
    // The quad's outputs, [row][tile], and pooled outputs, 2 rows of 8, [row][4-vector].
    vec4 rows[16];
    vec4 pooled4[4];
    [[unroll]] for (uint q = 0u; q < 4u; ++q) {
        // Down the columns (6 x 6 -> 4 x 6), then along the rows (-> 4 x 4).
        float col[6];
        float r[4];
        float mid[24];
        for (int j = 0; j < 6; ++j) {
            for (int i = 0; i < 6; ++i) col[i] = m4[6 * i + j][q];
            at4(col, r);
            for (int i = 0; i < 4; ++i) mid[6 * i + j] = r[i];
        }
        precise float v[16];
        for (int i = 0; i < 4; ++i) {
            for (int j = 0; j < 6; ++j) col[j] = mid[6 * i + j];
            at4(col, r);
            for (int j = 0; j < 4; ++j) {
                precise float a = r[j] + b;
                v[4 * i + j] = RELU ? (a > 0.0 ? a : 0.0) : a;
            }
        }
        [[unroll]] for (uint i = 0u; i < 4u; ++i) {
            precise vec4 row = vec4(v[4u * i], v[4u * i + 1u], v[4u * i + 2u], v[4u * i + 3u]);
            if (RESIDUAL) {
                uint y = y0 + i;
                uint x = x0 + 4u * q;
                row = row + texelFetch(res_in, int((((co % pc.res_c) * h + y) * w + x) / 4u));
                v[4u * i] = row.x;
                v[4u * i + 1u] = row.y;
                v[4u * i + 2u] = row.z;
                v[4u * i + 3u] = row.w;
            }
            rows[4u * i + q] = row;
        }
        if (POOL) {
            [[unroll]] for (uint p = 0u; p < 4u; ++p) {
                uint i = 2u * (p / 2u);
                uint j = 2u * (p % 2u);
                precise float pooled = ((v[4u * i + j] + v[4u * i + j + 1u]) + (v[4u * i + 4u + j] + v[4u * i + 5u + j])) * 0.25;
                // Pooled row i / 2, pixel 2 q + j / 2 of the quad's 8.
                pooled4[2u * (i / 2u) + q / 2u][2u * (q % 2u) + j / 2u] = pooled;
            }
        }
    }
    if (WRITE_OUT) {
        [[unroll]] for (uint i = 0u; i < 4u; ++i) {
            store_row(((co * h + y0 + i) * w + x0) / 16u, rows[4u * i], rows[4u * i + 1u],
                      rows[4u * i + 2u], rows[4u * i + 3u]);
        }
    }
    if (POOL) {
        uint first = (co * (h / 2u) + y0 / 2u) * (w / 2u) + x0 / 2u;
        [[unroll]] for (uint g = 0u; g < 2u; ++g) {
            store_pooled((first + g * (w / 2u)) / 8u, pooled4[2u * g], pooled4[2u * g + 1u]);
        }
    }
}
#endif
