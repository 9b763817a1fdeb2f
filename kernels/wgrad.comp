#version 460
// variants: partial=OP:1 reduce=OP:2 bias=OP:3 by_channel=OP:4
//
// Weight and bias gradients of a 3x3 convolution (stride 1, zero padding 1), f32:
//   dW[o][ci][ky][kx] = sum over pixels p of da[o][p] * x[ci][p + (ky - 1, kx - 1)]
//   db[o]             = sum over pixels p of da[o][p]
//
// partial: a workgroup is a tile of 64 columns x `band` rows for 4 output channels and one input
//   channel (gl_WorkGroupID = (tile, output-channel block, input channel)); its lane sums its
//   column down the band's rows (36 accumulators: 9 taps x 4 channels; rows narrower than 64
//   share the lanes, a pass covering 64 / w rows), then lane j < 36 adds the 64 lanes' sums in
//   lane order and writes the tile's partial sum [tile][o][ci][tap].
// reduce: grad[offset + j] += ((partial[0][j] + partial[1][j]) + partial[2][j]) ...
// bias: a workgroup per output channel; lane l sums pixels l, l + 64, ...; lane 0 adds the 64
//   sums in lane order: grad[offset + o] += that.
// by_channel (layers of few pixels, where a workgroup per channel pair would be all overhead):
//   an invocation per (output-channel block, input channel) sums every pixel in row-major order
//   and adds the 36 sums to grad directly.
// Every sum starts at +0 and rounds each product and sum (no FMA); src/train/reference.rs
// reproduces the order.

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    uvec4 u0;
    uvec4 u1;
} pc;

#if OP == 1 || OP == 4
layout(std430, set = 0, binding = 0) readonly buffer Da { float da[]; };
layout(std430, set = 0, binding = 1) readonly buffer X { float x_in[]; };

// Input channel ci's row yy at columns x - 1, x, x + 1; padding is an exact +0, like the
// reference's.
vec3 input_row(uint ci, int yy, uint x, uint h, uint w) {
    if (yy < 0 || yy >= int(h)) return vec3(0.0);
    uint row = (ci * h + uint(yy)) * w;
    return vec3(x > 0u ? x_in[row + x - 1u] : 0.0, x_in[row + x], x + 1u < w ? x_in[row + x + 1u] : 0.0);
}

// The output gradient of the 4 channels of block ob at pixel `at`.
vec4 da4(uint ob, uint pix, uint at) {
    return vec4(da[(4u * ob) * pix + at], da[(4u * ob + 1u) * pix + at],
                da[(4u * ob + 2u) * pix + at], da[(4u * ob + 3u) * pix + at]);
}

// One pixel's products added to the 9 taps' accumulators (rows y - 1, y, y + 1 of the window).
void accumulate(inout vec4 acc[9], vec4 d, vec3 row0, vec3 row1, vec3 row2) {
    precise vec4 t0 = acc[0] + d * row0.x;
    precise vec4 t1 = acc[1] + d * row0.y;
    precise vec4 t2 = acc[2] + d * row0.z;
    precise vec4 t3 = acc[3] + d * row1.x;
    precise vec4 t4 = acc[4] + d * row1.y;
    precise vec4 t5 = acc[5] + d * row1.z;
    precise vec4 t6 = acc[6] + d * row2.x;
    precise vec4 t7 = acc[7] + d * row2.y;
    precise vec4 t8 = acc[8] + d * row2.z;
    acc = vec4[9](t0, t1, t2, t3, t4, t5, t6, t7, t8);
}
#endif

#if OP == 1
layout(std430, set = 0, binding = 2) writeonly buffer Partial { float partial[]; };
shared float sums[36][64];

// u0 = (cin, cout, h, w), u1 = (band rows, column tiles, rows per pass)
void main() {
    uint cin = pc.u0.x, cout = pc.u0.y, h = pc.u0.z, w = pc.u0.w;
    uint band = pc.u1.x, xtiles = pc.u1.y, rows_per_pass = pc.u1.z;
    uint tile = gl_WorkGroupID.x;
    uint ob = gl_WorkGroupID.y;
    uint ci = gl_WorkGroupID.z;
    uint lane = gl_LocalInvocationID.x;
    // Rows narrower than 64 pixels share the lanes: lane l is column l mod w of the pass's
    // row l / w.
    uint row_lanes = min(w, 64u);
    uint x = (tile % xtiles) * 64u + lane % row_lanes;
    uint r = lane / row_lanes;
    uint y_begin = (tile / xtiles) * band;
    uint y_end = min(y_begin + band, h);
    precise vec4 acc[9];
    for (uint k = 0u; k < 9u; ++k) acc[k] = vec4(0.0);
    if (x < w && r < rows_per_pass) {
        uint pix = h * w;
        // The input rows y - 1, y, y + 1 at columns x - 1, x, x + 1; with one row a pass the
        // window rolls down, so each row is loaded once.
        vec3 row0 = input_row(ci, int(y_begin + r) - 1, x, h, w);
        vec3 row1 = input_row(ci, int(y_begin + r), x, h, w);
        vec3 row2;
        for (uint y = y_begin + r; y < y_end; y += rows_per_pass) {
            if (rows_per_pass == 1u || y == y_begin + r) {
                row2 = input_row(ci, int(y) + 1, x, h, w);
            } else {
                row0 = input_row(ci, int(y) - 1, x, h, w);
                row1 = input_row(ci, int(y), x, h, w);
                row2 = input_row(ci, int(y) + 1, x, h, w);
            }
            accumulate(acc, da4(ob, pix, y * w + x), row0, row1, row2);
            row0 = row1;
            row1 = row2;
        }
    }
    for (uint k = 0u; k < 9u; ++k) {
        for (uint j = 0u; j < 4u; ++j) sums[j * 9u + k][lane] = acc[k][j];
    }
    barrier();
    if (lane < 36u) {
        uint j = lane / 9u, k = lane % 9u;
        precise float s = sums[lane][0];
        for (uint l = 1u; l < 64u; ++l) s = s + sums[lane][l];
        uint o = 4u * ob + j;
        partial[((tile * cout + o) * cin + ci) * 9u + k] = s;
    }
}
#elif OP == 2
layout(std430, set = 0, binding = 0) readonly buffer Partial { float partial[]; };
layout(std430, set = 0, binding = 1) buffer Grad { float grad[]; };
// u0 = (values, tiles, offset)
void main() {
    uint n = pc.u0.x, tiles = pc.u0.y;
    uint j = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    if (j >= n) return;
    precise float s = partial[j];
    for (uint t = 1u; t < tiles; ++t) s = s + partial[t * n + j];
    precise float g = grad[pc.u0.z + j] + s;
    grad[pc.u0.z + j] = g;
}
#elif OP == 3
layout(std430, set = 0, binding = 0) readonly buffer Da { float da[]; };
layout(std430, set = 0, binding = 1) buffer Grad { float grad[]; };
shared float sums[64];
// u0 = (channels, pixels, offset)
void main() {
    uint o = gl_WorkGroupID.x;
    uint lane = gl_LocalInvocationID.x;
    uint px = pc.u0.y;
    precise float s = 0.0;
    for (uint p = lane; p < px; p += 64u) s = s + da[o * px + p];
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
    if (ob >= cout / 4u) return;
    uint pix = h * w;
    precise vec4 acc[9];
    for (uint k = 0u; k < 9u; ++k) acc[k] = vec4(0.0);
    for (uint y = 0u; y < h; ++y) {
        for (uint x = 0u; x < w; ++x) {
            accumulate(acc, da4(ob, pix, y * w + x), input_row(ci, int(y) - 1, x, h, w),
                       input_row(ci, int(y), x, h, w), input_row(ci, int(y) + 1, x, h, w));
        }
    }
    for (uint j = 0u; j < 4u; ++j) {
        for (uint k = 0u; k < 9u; ++k) {
            uint i = pc.u1.x + ((4u * ob + j) * cin + ci) * 9u + k;
            precise float g = grad[i] + acc[k][j];
            grad[i] = g;
        }
    }
}
#endif
