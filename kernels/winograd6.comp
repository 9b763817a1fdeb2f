#version 460
// variants: in=STAGE:0
// variants: in_up=STAGE:0,UPSAMPLE:1
// variants: in_c1=STAGE:0,LANE_CHANNELS:1
// variants: in_up_c1=STAGE:0,UPSAMPLE:1,LANE_CHANNELS:1
// variants: out_f32=STAGE:2,PREC:0
// variants: out_f16=STAGE:2,PREC:1
//
// Winograd F(6x6, 3x3)'s transforms (src/net/winograd.rs chooses the layers): the input
// transform V = B^T d B of 8 x 8 windows and the output transform y = A^T M A + bias with the
// fused epilogue (ReLU, residual, stores, 2x2 pooling), around kernels/winograd.comp's GEMM,
// which runs unchanged over the 64 positions. V's layout (v_index), M's, the push constants
// and the precisions are winograd.comp's.
//
// Tiles: ceil(H / 6) rows of tw = ceil(W / 6) rounded up to even, numbered row by row; the
// tiles past the image's right and bottom edges are computed like the others and their
// outputs dropped. An invocation takes the 4 tiles t0 .. t0 + 3 (t0 a multiple of 4) as two
// pairs of adjacent tiles of a row (tw is even, so a pair never straddles two rows; the two
// pairs may), and computes on 4-vectors whose component q is tile t0 + q: each component's
// arithmetic is a tile's alone, so the 4-vectors of V and M hold 4 adjacent columns as
// winograd.comp's do. A pair's 12 columns start at a multiple of 12 pixels, so its rows are
// whole 4-vectors of pixels (the input's fetches, the outputs' stores).
//
// Arithmetic order (src/net/winograd.rs follows it for the reference): every product and sum
// rounded (precise), the 1-D transforms as written in bt8() and at6(), applied first down the
// columns and then along the rows.

#extension GL_EXT_control_flow_attributes : require

#ifndef UPSAMPLE
#define UPSAMPLE 0
#endif
#ifndef PREC
#define PREC 0
#endif

#if PREC != 0
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define ST4 f16vec4
#define ST2 f16vec2
#define STORE(v) (clamp((v), -65504.0, 65504.0))
#else
#define ST4 vec4
#define ST2 vec2
#define STORE(v) (v)
#endif

#ifndef LANE_CHANNELS
#define LANE_CHANNELS 2
#endif
#if STAGE == 0
// 8 invocations of 4 tiles x 8 input channels, LANE_CHANNELS of them an invocation.
layout(local_size_x = 64 / LANE_CHANNELS, local_size_y = 1, local_size_z = 1) in;
#else
layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;
#endif

#include "winograd_common.glsl"

// Tile columns: ceil(W / 6) rounded up to even (src/net/winograd.rs grid).
uint tiles_wide() {
    return ((pc.width + 5u) / 6u + 1u) / 2u * 2u;
}

uint tile_count() {
    return tiles_wide() * ((pc.height + 5u) / 6u);
}

#if STAGE == 0
// The input (x_in), V and fetch4: include/winograd_common.glsl.

// B^T applied to 8 values (4 tiles at a time): the rows of the points 1 and -1, 1/2 and -1/2,
// 2 and -2 share their even and odd parts.
void bt8(inout vec4 d0, inout vec4 d1, inout vec4 d2, inout vec4 d3, inout vec4 d4,
         inout vec4 d5, inout vec4 d6, inout vec4 d7) {
    precise vec4 e1 = (d2 + d6) - 4.25 * d4;
    precise vec4 o1 = (d1 + d5) - 4.25 * d3;
    precise vec4 e2 = (d6 + 0.25 * d2) - 1.25 * d4;
    precise vec4 o2 = (0.5 * d1 - 2.5 * d3) + 2.0 * d5;
    precise vec4 e3 = d6 + 4.0 * (d2 - 1.25 * d4);
    precise vec4 o3 = (2.0 * d1 - 2.5 * d3) + 0.5 * d5;
    precise vec4 r0 = (d0 - d6) + 5.25 * (d4 - d2);
    precise vec4 r7 = (d7 - d1) + 5.25 * (d3 - d5);
    precise vec4 r1 = e1 + o1;
    precise vec4 r2 = e1 - o1;
    precise vec4 r3 = e2 + o2;
    precise vec4 r4 = e2 - o2;
    precise vec4 r5 = e3 + o3;
    precise vec4 r6 = e3 - o3;
    d0 = r0; d1 = r1; d2 = r2; d3 = r3; d4 = r4; d5 = r5; d6 = r6; d7 = r7;
}

#define BT8_COL(j) bt8(d[j], d[8 + j], d[16 + j], d[24 + j], d[32 + j], d[40 + j], d[48 + j], d[56 + j])
#define BT8_ROW(i) bt8(d[8 * i], d[8 * i + 1], d[8 * i + 2], d[8 * i + 3], d[8 * i + 4], d[8 * i + 5], d[8 * i + 6], d[8 * i + 7])

#if UPSAMPLE
// align_corners: output position p samples source position s = p * step, between lo =
// floor(s) and hi = min(lo + 1, n - 1) with fraction s - lo. The 8 window positions 6b - 1 ..
// 6b + 6 of tile b read the source samples 3b - 1 .. 3b + 3 (step < 1/2); the rounding of s can
// put lo one lower where p * step is an integer (the last pixel, where 6 divides the size), so
// a tile keeps the 6 samples from 3b - 2: per window position, lo and hi as offsets 0..5 into
// them, the fraction, and whether it is inside the image.
struct Taps {
    uint lo[8];
    uint hi[8];
    float f[8];
    bool inside[8];
};

Taps taps(uint b, uint n_out, uint n_in, float step) {
    Taps a;
    [[unroll]] for (int k = 0; k < 8; ++k) {
        int p = int(6u * b) - 1 + k;
        a.inside[k] = p >= 0 && p < int(n_out);
        precise float s = float(max(p, 0)) * step;
        int lo = int(s);
        precise float f = s - float(lo);
        a.f[k] = f;
        a.lo[k] = uint(lo - (3 * int(b) - 2));
        a.hi[k] = uint(min(lo + 1, int(n_in) - 1) - (3 * int(b) - 2));
    }
    return a;
}

// Sample o (0..5) of 6, by selects (a dynamically indexed local array is written and read lane
// by lane on lavapipe).
float pick6(float c0, float c1, float c2, float c3, float c4, float c5, uint o) {
    return o == 0u ? c0 : (o == 1u ? c1 : (o == 2u ? c2 : (o == 3u ? c3 : (o == 4u ? c4 : c5))));
}

float lerp_exact(float a, float b, float f) {
    precise float v = a + f * (b - a);
    return v;
}

// Pair (ty, tx, tx + 1)'s windows into components q0 and q0 + 1 of d: per source row 3 ty - 2
// .. 3 ty + 3 (clamped) the 16 pixels from 4 floor(6 k / 4) - 4 (k = tx / 2, the pair's
// column), which hold both tiles' 6 samples (from offset 2 + 3 q' for even k, 4 + 3 q' for
// odd); each source row interpolated at the 8 window columns, then each window row between its
// two source rows, top + fy * (bottom - top), the reference's order; zero outside the image.
void load_pair(uint ci, bool live, uint ty, uint tx, int q0, inout vec4 d[64]) {
    uint k = tx / 2u;
    uint plane = ci * pc.in_h;
    int groups = int(pc.in_w / 4u);
    int g0 = int(6u * k / 4u) - 1;
    bool odd = (k & 1u) != 0u;
    Taps ry = taps(ty, pc.height, pc.in_h, pc.up_sy);
    Taps rx0 = taps(tx, pc.width, pc.in_w, pc.up_sx);
    Taps rx1 = taps(tx + 1u, pc.width, pc.in_w, pc.up_sx);
    // Horizontally interpolated source rows: h0 for tile tx, h1 for tx + 1, [row][column].
    float h0[48];
    float h1[48];
    [[unroll]] for (int r = 0; r < 6; ++r) {
        int row = clamp(3 * int(ty) - 2 + r, 0, int(pc.in_h) - 1);
        vec4 g[4];
        [[unroll]] for (int e = 0; e < 4; ++e) g[e] = fetch4(plane, row, g0 + e, groups);
        float c[9];
        [[unroll]] for (int e = 0; e < 9; ++e) {
            c[e] = odd ? g[(e + 4) / 4][(e + 4) % 4] : g[(e + 2) / 4][(e + 2) % 4];
        }
        [[unroll]] for (int j = 0; j < 8; ++j) {
            h0[8 * r + j] = lerp_exact(pick6(c[0], c[1], c[2], c[3], c[4], c[5], rx0.lo[j]),
                                       pick6(c[0], c[1], c[2], c[3], c[4], c[5], rx0.hi[j]),
                                       rx0.f[j]);
            h1[8 * r + j] = lerp_exact(pick6(c[3], c[4], c[5], c[6], c[7], c[8], rx1.lo[j]),
                                       pick6(c[3], c[4], c[5], c[6], c[7], c[8], rx1.hi[j]),
                                       rx1.f[j]);
        }
    }
    [[unroll]] for (int i = 0; i < 8; ++i) {
        [[unroll]] for (int j = 0; j < 8; ++j) {
            float a0 = pick6(h0[j], h0[8 + j], h0[16 + j], h0[24 + j], h0[32 + j], h0[40 + j], ry.lo[i]);
            float b0 = pick6(h0[j], h0[8 + j], h0[16 + j], h0[24 + j], h0[32 + j], h0[40 + j], ry.hi[i]);
            float a1 = pick6(h1[j], h1[8 + j], h1[16 + j], h1[24 + j], h1[32 + j], h1[40 + j], ry.lo[i]);
            float b1 = pick6(h1[j], h1[8 + j], h1[16 + j], h1[24 + j], h1[32 + j], h1[40 + j], ry.hi[i]);
            float v0 = lerp_exact(a0, b0, ry.f[i]);
            float v1 = lerp_exact(a1, b1, ry.f[i]);
            d[8 * i + j][q0] = live && ry.inside[i] && rx0.inside[j] ? v0 : 0.0;
            d[8 * i + j][q0 + 1] = live && ry.inside[i] && rx1.inside[j] ? v1 : 0.0;
        }
    }
}
#else
// Pair (ty, tx, tx + 1)'s 8 x 14 window (rows 6 ty - 1 .., columns 6 tx - 1 ..) into
// components q0 and q0 + 1 of d: per row the 5 groups from pixel 6 tx - 4, zero outside the
// image.
void load_pair(uint ci, bool live, uint ty, uint tx, int q0, inout vec4 d[64]) {
    uint plane = ci * pc.height;
    int groups = int(pc.width / 4u);
    int x_first = int(6u * tx) - 4;
    [[unroll]] for (int i = 0; i < 8; ++i) {
        int y = int(6u * ty) - 1 + i;
        bool yin = live && y >= 0 && y < int(pc.height);
        int yc = clamp(y, 0, int(pc.height) - 1);
        vec4 g[5];
        [[unroll]] for (int e = 0; e < 5; ++e) g[e] = fetch4(plane, yc, x_first / 4 + e, groups);
        [[unroll]] for (int j = 0; j < 8; ++j) {
            // Tile tx's column j is pixel 3 + j of the groups, tile tx + 1's 9 + j.
            int x0 = x_first + 3 + j;
            int x1 = x_first + 9 + j;
            d[8 * i + j][q0] = yin && x0 >= 0 && x0 < int(pc.width) ? g[(3 + j) / 4][(3 + j) % 4] : 0.0;
            d[8 * i + j][q0 + 1] = yin && x1 < int(pc.width) ? g[(9 + j) / 4][(9 + j) % 4] : 0.0;
        }
    }
}
#endif

// V of channel ci for the 4 tiles from t0, a 4-vector of them per position.
void transform_tiles(uint ci, uint t0, out vec4 d[64]) {
    uint tw = tiles_wide();
    uint tiles = tile_count();
    // Pairs past the last tile (the GEMM's padding columns) load zeros (a mask, not a branch).
    [[unroll]] for (int p = 0; p < 2; ++p) {
        uint t = t0 + 2u * uint(p);
        load_pair(ci, t < tiles, t / tw, t % tw, 2 * p, d);
    }
    // Down the columns, then along the rows.
    BT8_COL(0); BT8_COL(1); BT8_COL(2); BT8_COL(3);
    BT8_COL(4); BT8_COL(5); BT8_COL(6); BT8_COL(7);
    BT8_ROW(0); BT8_ROW(1); BT8_ROW(2); BT8_ROW(3);
    BT8_ROW(4); BT8_ROW(5); BT8_ROW(6); BT8_ROW(7);
}

void main() {
    // A workgroup: one 32-column block of V (8 invocations of 4 tiles, x) x 8 input channels
    // (y), as winograd.comp's input transform: a lane transforms its 4 tiles in LANE_CHANNELS
    // channels and stores them at once.
    uint t0 = 32u * gl_WorkGroupID.x + 4u * (gl_LocalInvocationID.x % 8u);
    uint ci = 8u * gl_WorkGroupID.y + LANE_CHANNELS * (gl_LocalInvocationID.x / 8u);
    // Written out, as winograd.comp's.
    vec4 a[64];
    transform_tiles(ci, t0, a);
#if LANE_CHANNELS == 2
    vec4 b[64];
    transform_tiles(ci + 1u, t0, b);
    [[unroll]] for (uint k = 0u; k < 64u; ++k) store_v(k, ci, t0, a[k], b[k]);
#else
    [[unroll]] for (uint k = 0u; k < 64u; ++k) store_v(k, ci, t0, a[k]);
#endif
}
#endif

#if STAGE == 2
#include "spec_ids.glsl"
layout(constant_id = SPEC_WINOGRAD_POOL) const bool POOL = false;
layout(constant_id = SPEC_WINOGRAD_RESIDUAL) const bool RESIDUAL = false;
layout(constant_id = SPEC_WINOGRAD_WRITE_OUT) const bool WRITE_OUT = true;
layout(constant_id = SPEC_WINOGRAD_RELU) const bool RELU = true;

// M fetched through an RGBA32F view (4 tiles a texel), the outputs stored a 4-vector of pixels
// at a time (a pair's row is 3 of them), the pooled outputs a pair of pixels at a time (a pair's
// pooled row, 6 pixels from an even column), the residual fetched through a 4-vector view
// (RGBA32F, or RGBA16F with f16 storage).
layout(set = 0, binding = 0) uniform samplerBuffer m_in;  // m_index, 4-vectors of t
layout(std430, set = 0, binding = 1) readonly buffer Bias { float bias[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Out { ST4 y_out[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Pooled { ST2 y_pool[]; };
layout(set = 0, binding = 4) uniform samplerBuffer res_in;  // 4-vectors of pixels

// A^T applied to 8 values (4 tiles at a time).
void at6(vec4 m0, vec4 m1, vec4 m2, vec4 m3, vec4 m4, vec4 m5, vec4 m6, vec4 m7,
         out vec4 r0, out vec4 r1, out vec4 r2, out vec4 r3, out vec4 r4, out vec4 r5) {
    precise vec4 a1 = m1 + m2;
    precise vec4 s1 = m1 - m2;
    precise vec4 a2 = m3 + m4;
    precise vec4 s2 = m3 - m4;
    precise vec4 a3 = m5 + m6;
    precise vec4 s3 = m5 - m6;
    precise vec4 y0 = ((m0 + a1) + a2) + a3;
    precise vec4 y1 = (s1 + 2.0 * s2) + 0.5 * s3;
    precise vec4 y2 = (a1 + 4.0 * a2) + 0.25 * a3;
    precise vec4 y3 = (s1 + 8.0 * s2) + 0.125 * s3;
    precise vec4 y4 = (a1 + 16.0 * a2) + 0.0625 * a3;
    precise vec4 y5 = ((s1 + 32.0 * s2) + 0.03125 * s3) + m7;
    r0 = y0; r1 = y1; r2 = y2; r3 = y3; r4 = y4; r5 = y5;
}

// Column j of the 4 tiles' M, down the column: mid[8 i + j] is row i of column j.
#define M_AT(k) texelFetch(m_in, int(mbase + uint(k) * mstep))
#define AT6_COL(j) at6(M_AT(j), M_AT(8 + j), M_AT(16 + j), M_AT(24 + j), M_AT(32 + j), \
                       M_AT(40 + j), M_AT(48 + j), M_AT(56 + j), mid[j], mid[8 + j], \
                       mid[16 + j], mid[24 + j], mid[32 + j], mid[40 + j])
#define AT6_ROW(i) at6(mid[8 * i], mid[8 * i + 1], mid[8 * i + 2], mid[8 * i + 3], \
                       mid[8 * i + 4], mid[8 * i + 5], mid[8 * i + 6], mid[8 * i + 7], \
                       o[0], o[1], o[2], o[3], o[4], o[5]); \
                   emit_row(co, i, t0, tw, tiles, b, o, rows)

// Output row i of the 4 tiles (o[j] component q: column j of tile t0 + q) through bias, ReLU
// and the residual, stored where inside the image; rows[3 p + g] keeps pair p's 4-vector g of
// the row, and on odd rows the 2 x 2 pools of this row and the one before are stored.
void emit_row(uint co, uint i, uint t0, uint tw, uint tiles, float b, vec4 o[6],
              inout vec4 rows[6]) {
    uint h = pc.height;
    uint w = pc.width;
    vec4 above[6] = rows;
    [[unroll]] for (int p = 0; p < 2; ++p) {
        uint t = t0 + 2u * uint(p);
        uint y = 6u * (t / tw) + i;
        uint x0 = 6u * (t % tw);
        int q = 2 * p;
        vec4 g[3] = vec4[3](vec4(o[0][q], o[1][q], o[2][q], o[3][q]),
                            vec4(o[4][q], o[5][q], o[0][q + 1], o[1][q + 1]),
                            vec4(o[2][q + 1], o[3][q + 1], o[4][q + 1], o[5][q + 1]));
        [[unroll]] for (int e = 0; e < 3; ++e) {
            uint x = x0 + 4u * uint(e);
            bool inside = t < tiles && y < h && x < w;
            precise vec4 a = g[e] + b;
            if (RELU) a = mix(vec4(0.0), a, greaterThan(a, vec4(0.0)));
            if (RESIDUAL && inside) {
                a = a + texelFetch(res_in, int((((co % pc.res_c) * h + y) * w + x) / 4u));
            }
            rows[3 * p + e] = a;
            if (WRITE_OUT && inside) y_out[((co * h + y) * w + x) / 4u] = ST4(STORE(a));
            if (POOL && (i & 1u) == 1u && inside) {
                vec4 top = above[3 * p + e];
                vec2 pooled = ((top.xz + top.yw) + (a.xz + a.yw)) * 0.25;
                y_pool[((co * (h / 2u) + y / 2u) * (w / 2u) + x / 2u) / 2u] = ST2(STORE(pooled));
            }
        }
    }
}

void main() {
    // Workgroups as winograd.comp's output transform: x the group of columns x 2 + co % 2.
    uint t0 = 4u * ((gl_WorkGroupID.x / 2u) * gl_WorkGroupSize.x + gl_LocalInvocationID.x);
    uint co = 2u * gl_WorkGroupID.y + gl_WorkGroupID.x % 2u;
    uint tw = tiles_wide();
    uint tiles = tile_count();
    if (t0 >= tiles) return;
    float b = bias[co];
    // m_index(k, co, t0) / 4, one position (cout x Tp values) per k.
    uint mbase = m_index(0u, co, t0) / 4u;
    uint mstep = pc.cout * pc.tiles_p / 4u;
    // Down the columns (8 x 8 -> 6 x 8), then along the rows, each row stored as it is done.
    vec4 mid[48];
    AT6_COL(0); AT6_COL(1); AT6_COL(2); AT6_COL(3);
    AT6_COL(4); AT6_COL(5); AT6_COL(6); AT6_COL(7);
    vec4 o[6];
    vec4 rows[6];
    AT6_ROW(0u); AT6_ROW(1u); AT6_ROW(2u); AT6_ROW(3u); AT6_ROW(4u); AT6_ROW(5u);
}
#endif
