#version 460
// variants: partial=OP:1
// variants: partial_narrow=OP:1,NARROW:1
// variants: reduce=OP:2
// variants: bias=OP:3
// variants: by_channel=OP:4
//
// Weight and bias gradients of a 3x3 convolution (stride 1, zero padding 1), f32:
//   dW[o][ci][ky][kx] = sum over pixels p of da[o][p] * x[ci][p + (ky - 1, kx - 1)]
//   db[o]             = sum over pixels p of da[o][p]
//
// partial: a workgroup is a tile of 64 columns x `band` rows for 8 output channels and one input
//   channel (gl_WorkGroupID = (input channel, output-channel block, tile)); its lane sums its
//   column down the band's rows (72 accumulators: 9 taps x 8 channels; 8 channels a block share
//   each input fetch: 11 gathers per pixel for 72 multiply-adds, where 4 channels took 7 for 36).
//   Rows narrower than 64 share the lanes, a pass covering 64 / w rows (the partial_narrow
//   variant: with 2 rows a pass the window keeps its last row, with more it loads the 3 rows
//   afresh; the other variant rolls the window down a row at a time). Each group of 8 lanes then
//   adds its sums in a fixed tree, ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7)), by subgroup
//   shuffles (no shared memory: on lavapipe a shared-memory access is a loop over the lanes), and
//   writes the part [tile * 8 + group][o][ci][tap].
// reduce: grad[offset + j] += ((part[0][j] + part[1][j]) + part[2][j]) ...
// bias: a workgroup per output channel; lane l sums pixels l, l + 64, ...; lane 0 adds the 64
//   sums in lane order: grad[offset + o] += that.
// by_channel (layers of few pixels, where a workgroup per channel pair would be all overhead):
//   an invocation per (output-channel block, input channel) sums every pixel in row-major order
//   and adds the 72 sums to grad directly.
// How channels are blocked does not change any sum's order. Every sum starts at +0 and rounds
// each product and sum (no FMA); src/train/reference.rs reproduces the order.

#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require

layout(local_size_x = 64) in;

// Inputs are read as R32F texels: on lavapipe a texel fetch is one vector gather, a
// storage-buffer load a loop over the lanes.
#define FETCH(t, i) texelFetch(t, int(i)).x

layout(push_constant) uniform Push {
    uvec4 u0;
    uvec4 u1;
} pc;

#ifndef NARROW
#define NARROW 0
#endif

#if OP == 1 || OP == 4
layout(set = 0, binding = 0) uniform samplerBuffer da;
layout(set = 0, binding = 1) uniform samplerBuffer x_in;

// Input channel ci's row yy at columns x - 1, x, x + 1; padding is an exact +0, like the
// reference's.
vec3 input_row(uint ci, int yy, uint x, uint h, uint w) {
    // Fetched unconditionally at clamped positions, then selected: a fetch under a per-lane
    // condition costs a branch.
    uint row = (ci * h + uint(clamp(yy, 0, int(h) - 1))) * w;
    vec3 v = vec3(FETCH(x_in, row + max(x, 1u) - 1u), FETCH(x_in, row + x),
                  FETCH(x_in, row + min(x + 1u, w - 1u)));
    bool inside = yy >= 0 && yy < int(h);
    return vec3(inside && x > 0u ? v.x : 0.0, inside ? v.y : 0.0, inside && x + 1u < w ? v.z : 0.0);
}

// Output channels per block (src/train/plan.rs WGRAD_CHANNEL_BLOCK).
#define OB 8u

// Input channel ci at row yy, column x (x < w), +0 outside the rows.
float input_value(uint ci, int yy, uint x, uint h, uint w) {
    float v = FETCH(x_in, (ci * h + uint(clamp(yy, 0, int(h) - 1))) * w + x);
    return yy >= 0 && yy < int(h) ? v : 0.0;
}

// The output gradient of channels 4h .. 4h + 3 of block ob at pixel `at` (h = 0, 1).
vec4 da4(uint ob, uint h, uint pix, uint at) {
    uint o = OB * ob + 4u * h;
    return vec4(FETCH(da, o * pix + at), FETCH(da, (o + 1u) * pix + at),
                FETCH(da, (o + 2u) * pix + at), FETCH(da, (o + 3u) * pix + at));
}

// One pixel's products added to the accumulators of block ob's channels: acc[9 h + tap] holds
// channels 4h .. 4h + 3 (window rows y - 1, y, y + 1 give taps 0-2, 3-5, 6-8). Written out
// with constant indices: a dynamically indexed array would live in memory.
#define ACCUMULATE_HALF(H)                                                                     \
    {                                                                                          \
        vec4 d = da4(ob, H, pix, at);                                                          \
        precise vec4 t0 = acc[9 * H] + d * row0.x;                                             \
        precise vec4 t1 = acc[9 * H + 1] + d * row0.y;                                         \
        precise vec4 t2 = acc[9 * H + 2] + d * row0.z;                                         \
        precise vec4 t3 = acc[9 * H + 3] + d * row1.x;                                         \
        precise vec4 t4 = acc[9 * H + 4] + d * row1.y;                                         \
        precise vec4 t5 = acc[9 * H + 5] + d * row1.z;                                         \
        precise vec4 t6 = acc[9 * H + 6] + d * row2.x;                                         \
        precise vec4 t7 = acc[9 * H + 7] + d * row2.y;                                         \
        precise vec4 t8 = acc[9 * H + 8] + d * row2.z;                                         \
        acc[9 * H] = t0;                                                                       \
        acc[9 * H + 1] = t1;                                                                   \
        acc[9 * H + 2] = t2;                                                                   \
        acc[9 * H + 3] = t3;                                                                   \
        acc[9 * H + 4] = t4;                                                                   \
        acc[9 * H + 5] = t5;                                                                   \
        acc[9 * H + 6] = t6;                                                                   \
        acc[9 * H + 7] = t7;                                                                   \
        acc[9 * H + 8] = t8;                                                                   \
    }
void accumulate(inout vec4 acc[18], uint ob, uint pix, uint at, vec3 row0, vec3 row1, vec3 row2) {
    ACCUMULATE_HALF(0u)
    ACCUMULATE_HALF(1u)
}
#endif

#if OP == 1
layout(std430, set = 0, binding = 2) writeonly buffer Partial { float partial[]; };

// The sum of v over this lane's group of 8, in the fixed tree order; every lane of the group
// gets the same bits (each add's operands are the same pair, and addition commutes).
vec4 group_sum(vec4 v) {
    precise vec4 a = v + subgroupShuffleXor(v, 1u);
    precise vec4 b = a + subgroupShuffleXor(a, 2u);
    precise vec4 c = b + subgroupShuffleXor(b, 4u);
    return c;
}

// u0 = (cin, cout, h, w), u1 = (band rows, column tiles, rows per pass)
void main() {
    uint cin = pc.u0.x, cout = pc.u0.y, h = pc.u0.z, w = pc.u0.w;
    uint band = pc.u1.x, xtiles = pc.u1.y, rows_per_pass = pc.u1.z;
    // Workgroups run in order of gl_WorkGroupID.x first: making it the input channel keeps
    // consecutive workgroups on the same 4 output-gradient planes, which stay in the caches.
    uint ci = gl_WorkGroupID.x;
    uint ob = gl_WorkGroupID.y;
    uint tile = gl_WorkGroupID.z;
    uint lane = gl_LocalInvocationID.x;
    // Rows narrower than 64 pixels share the lanes: lane l is column l mod w of the pass's
    // row l / w.
    uint row_lanes = min(w, 64u);
    uint x = (tile % xtiles) * 64u + lane % row_lanes;
    uint r = lane / row_lanes;
    uint y_begin = (tile / xtiles) * band;
    uint y_end = min(y_begin + band, h);
    precise vec4 acc[18];
    for (uint k = 0u; k < 18u; ++k) acc[k] = vec4(0.0);
    if (x < w && r < rows_per_pass) {
        uint pix = h * w;
        // The input rows y - 1, y, y + 1 at columns x - 1, x, x + 1; the window moves down
        // by rows_per_pass and keeps the rows it still covers.
        // (Separate variants, not a branch: lavapipe runs both sides of a per-lane if.)
#if NARROW
        uint y = y_begin + r;
        vec3 row0 = input_row(ci, int(y) - 1, x, h, w);
        for (; y < y_end; y += rows_per_pass) {
            vec3 row1 = input_row(ci, int(y), x, h, w);
            vec3 row2 = input_row(ci, int(y) + 1, x, h, w);
            accumulate(acc, ob, pix, y * w + x, row0, row1, row2);
            row0 = rows_per_pass == 2u ? row2 : input_row(ci, int(y + rows_per_pass) - 1, x, h, w);
        }
#else
        vec3 row0 = input_row(ci, int(y_begin) - 1, x, h, w);
        vec3 row1 = input_row(ci, int(y_begin), x, h, w);
        for (uint y = y_begin; y < y_end; ++y) {
            vec3 row2 = input_row(ci, int(y) + 1, x, h, w);
            accumulate(acc, ob, pix, y * w + x, row0, row1, row2);
            row0 = row1;
            row1 = row2;
        }
#endif
    }
    vec4 sums[18];
    for (uint k = 0u; k < 18u; ++k) sums[k] = group_sum(acc[k]);
    // Lane j of a group writes output channel j's 9 sums (a store is a loop over the lanes,
    // whichever are active; each picks its channel by 4 selects, a constant-indexed array).
    uint part = tile * 8u + lane / 8u;
    uint j = lane % 8u;
    uint c = j % 4u;
    for (uint k = 0u; k < 9u; ++k) {
        vec4 q = j < 4u ? sums[k] : sums[9u + k];
        float v = c == 0u ? q.x : c == 1u ? q.y : c == 2u ? q.z : q.w;
        partial[((part * cout + OB * ob + j) * cin + ci) * 9u + k] = v;
    }
}
#elif OP == 2
layout(set = 0, binding = 0) uniform samplerBuffer partial;
layout(std430, set = 0, binding = 1) buffer Grad { float grad[]; };
// u0 = (values, parts, offset)
void main() {
    uint n = pc.u0.x, parts = pc.u0.y;
    uint j = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    if (j >= n) return;
    precise float s = FETCH(partial, j);
    for (uint t = 1u; t < parts; ++t) s = s + FETCH(partial, t * n + j);
    precise float g = grad[pc.u0.z + j] + s;
    grad[pc.u0.z + j] = g;
}
#elif OP == 3
layout(set = 0, binding = 0) uniform samplerBuffer da;
layout(std430, set = 0, binding = 1) buffer Grad { float grad[]; };
shared float sums[64];
// u0 = (channels, pixels, offset)
void main() {
    uint o = gl_WorkGroupID.x;
    uint lane = gl_LocalInvocationID.x;
    uint px = pc.u0.y;
    precise float s = 0.0;
    for (uint p = lane; p < px; p += 64u) s = s + FETCH(da, o * px + p);
    sums[lane] = s;
    barrier();
    if (lane == 0u) {
        precise float t = sums[0];
        for (uint l = 1u; l < 64u; ++l) t = t + sums[l];
        precise float g = grad[pc.u0.z + o] + t;
        grad[pc.u0.z + o] = g;
    }
}
#elif OP == 4
layout(std430, set = 0, binding = 2) buffer Grad { float grad[]; };
// u0 = (cin, cout, h, w), u1 = (offset)
void main() {
    uint cin = pc.u0.x, cout = pc.u0.y, h = pc.u0.z, w = pc.u0.w;
    uint id = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uint ci = id % cin;
    uint ob = id / cin;
    if (ob >= cout / OB) return;
    uint pix = h * w;
    precise vec4 acc[18];
    for (uint k = 0u; k < 18u; ++k) acc[k] = vec4(0.0);
    for (uint y = 0u; y < h; ++y) {
        vec3 row0 = input_row(ci, int(y) - 1, 0u, h, w);
        vec3 row1 = input_row(ci, int(y), 0u, h, w);
        vec3 row2 = input_row(ci, int(y) + 1, 0u, h, w);
        for (uint x = 0u; x < w; ++x) {
            accumulate(acc, ob, pix, y * w + x, row0, row1, row2);
            // The window moves one column right: keep the columns it still covers.
            row0 = vec3(row0.yz, 0.0);
            row1 = vec3(row1.yz, 0.0);
            row2 = vec3(row2.yz, 0.0);
            if (x + 2u < w) {
                row0.z = input_value(ci, int(y) - 1, x + 2u, h, w);
                row1.z = input_value(ci, int(y), x + 2u, h, w);
                row2.z = input_value(ci, int(y) + 1, x + 2u, h, w);
            }
        }
    }
    for (uint j = 0u; j < OB; ++j) {
        for (uint k = 0u; k < 9u; ++k) {
            uint i = pc.u1.x + ((OB * ob + j) * cin + ci) * 9u + k;
            precise float g = grad[i] + acc[9u * (j / 4u) + k][j % 4u];
            grad[i] = g;
        }
    }
}
#endif
