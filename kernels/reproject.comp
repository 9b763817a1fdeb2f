#version 460
// variants: weights=
// variants: visibility=VISIBILITY:1
// Layered synthesis: each target view composited front to back over the depth layers of the
// source views (raycast.comp's layered output). Layer k of source s is shifted by its constant
// parallax for the target (a tap: integer offset and fraction), resampled (bilinear or
// Catmull-Rom), and the sources that cover the pixel are blended by their weights; the blended
// layer is composited under what lies in front of it, until the alpha reaches the
// early-termination threshold.
// The source frames may be larger than the targets' (the centre camera, widened to hold every
// view): the taps' offsets include the margin, and clamps and the frame test are the sources'.
//
// An invocation takes 4 neighbouring pixels of a row: they share each layer's tap, weight and tile
// flags, and their footprints share a block of texels: 5 x 2 bilinear, 7 x 4 Catmull-Rom, 7 x 1
// Catmull-Rom along a row.
//
// With VISIBILITY, each texel is weighted by what its source sees of it, the transmittance in front
// of the layer (1 - the front alpha of layer_tiles.comp's front pass): the blend sums the weighted
// texels and, apart, the weighted front alpha, and divides by the weights less that (what the
// sources see); a layer that the sources see less than MIN_SEEN of their weight adds nothing. A
// surface cut by a slab boundary then keeps its coverage (each slab's resampled edge is divided by
// its own resampled visibility, where the blend by weight leaves a crack of partial alpha). A
// block that reads only zeros is still skipped and counts as seen whole: a source's visibility
// weighs only where it holds something near the pixel.
//
// Arithmetic contract with the Rust reference (src/layered/reproject_ref.rs): every float result
// is `precise` and computed in the order written here, so the views match bit for bit wherever
// the arithmetic is ours; the one operation Vulkan does not fix exactly is the division by the
// weight sum (with VISIBILITY, by what the sources see).

#include "spec_ids.glsl"
#ifndef VISIBILITY
#define VISIBILITY 0
#endif
layout(local_size_x_id = SPEC_LOCAL_X, local_size_y_id = SPEC_LOCAL_Y, local_size_z = 1) in;
// Catmull-Rom (4 x 4 texels, weights from the host) instead of bilinear resampling.
layout(constant_id = SPEC_REPROJECT_CUBIC) const bool CUBIC = false;
// Every tap's vertical fraction is 0 (a row of views with its sources on it): the Catmull-Rom
// weights along y are then (0, 1, 0, 0), the vertical sum gives its second row back exactly
// (the other rows' terms are zeros of either sign added to it), and only that row is fetched.
layout(constant_id = SPEC_REPROJECT_ROW) const bool ROW = false;

const int TILE = 8;
// The least share of the sources' weight that has to see a layer for it to count.
const float MIN_SEEN = 1.0 / 1024.0;

// Inputs are texel buffers: on lavapipe a texel fetch is one gather, a storage load a loop over
// the lanes.
// [source][layer][y][x], premultiplied RGBA.
layout(set = 0, binding = 0) uniform samplerBuffer layers;
// [target][source][layer]: integer offset x, y (exact in f32), fraction x, y; with CUBIC two more
// texels follow each: the Catmull-Rom weights along x and along y.
layout(set = 0, binding = 1) uniform samplerBuffer taps;
// [target][source]
layout(set = 0, binding = 2) uniform samplerBuffer weights;
// [source][layer][tile y][tile x]: 0 where a footprint with its top-left texel in the tile reads
// only zeros (layer_tiles.comp). A block whose first and last columns' tiles are both 0 reads
// only zeros (the block spans at most the next tile, whose flag covers the rest), adds exactly
// zero, and its fetches are skipped.
layout(set = 0, binding = 3) uniform samplerBuffer tile_flags;
// [target][y][x]
layout(std430, set = 0, binding = 4) writeonly buffer Out { vec4 out_rgba[]; };
// [target][target tile y][target tile x]: the first layer and one past the last whose blocks may
// read anything (layer_tiles.comp's ranges); the other layers add exactly zero and are skipped.
layout(set = 0, binding = 5) uniform samplerBuffer layer_ranges;
#if VISIBILITY
// [source][layer][y][x]: the alpha in front of each layer texel (layer_tiles.comp's front pass).
layout(set = 0, binding = 6) uniform samplerBuffer front;
#endif

layout(push_constant) uniform Push {
    uint width;       // target views
    uint height;
    uint src_width;   // source layers (wider than the targets for a centre camera)
    uint src_height;
    uint layer_count;
    uint sources;
    uint targets;
    float early_termination;
    uint tiles_x;
    uint tiles_y;
    uint target_tiles_x;
    uint target_tiles_y;
} pc;

const uint PIX = 4u;

// One pixel's share of one source's layer: a bilinear sample of the texels (a, b on the upper
// row, c, d below), times its weight where the sample lies on the source's frame.
void take(float sx, float sy, float xmax, float ymax, vec2 frac, float wt, vec4 a, vec4 b,
          vec4 c, vec4 d, inout vec4 sum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise vec4 top = a + frac.x * (b - a);
    precise vec4 bot = c + frac.x * (d - c);
    precise vec4 v = top + frac.y * (bot - top);
    precise vec4 sum2 = sum + wt * v;
    sum = sum2;
}

// The same for the front alpha of the four texels.
void take_front(float sx, float sy, float xmax, float ymax, vec2 frac, float wt, float a, float b,
                float c, float d, inout float hidden) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise float top = a + frac.x * (b - a);
    precise float bot = c + frac.x * (d - c);
    precise float v = top + frac.y * (bot - top);
    precise float hidden2 = hidden + wt * v;
    hidden = hidden2;
}

// A source's weight, where its sample lies on the frame (every such source counts, whether its
// block reads anything or only zeros).
void take_weight(float sx, float sy, float xmax, float ymax, float wt, inout float wsum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise float wsum2 = wsum + wt;
    wsum = wsum2;
}

// A resampled value clamped to [0, 1] and to premultiplied colour.
vec4 clamp_premultiplied(vec4 v) {
    v = clamp(v, vec4(0.0), vec4(1.0));
    return vec4(min(v.rgb, vec3(v.a)), v.a);
}

// Composites a blended layer under the pixel's accumulation (once it is not yet opaque). With
// VISIBILITY, `hidden` is the weighted front alpha: the layer is divided by what the sources see.
void composite(vec4 sum, float wsum, float hidden, inout vec4 acc, inout bool done) {
    if (done || !(wsum > 0.0)) {
        return;
    }
    precise float keep = 1.0 - acc.a;
#if VISIBILITY
    precise float seen = wsum - hidden;
    precise float least = wsum * MIN_SEEN;
    if (!(seen > least)) {
        return;
    }
    precise vec4 acc2 = acc + keep * clamp_premultiplied(sum / seen);
#else
    precise vec4 acc2 = acc + keep * (sum / wsum);
#endif
    acc = acc2;
    if (acc.a >= pc.early_termination) {
        done = true;
    }
}

// A layer texel; with VISIBILITY times the transmittance in front of it, whose complement (the
// front alpha) is `u`.
vec4 fetch(int base, int x, int y, out float u) {
    int i = base + y * int(pc.src_width) + x;
    vec4 l = texelFetch(layers, i);
#if VISIBILITY
    u = texelFetch(front, i).x;
    precise float t = 1.0 - u;
    precise vec4 q = l * t;
    return q;
#else
    u = 0.0;
    return l;
#endif
}

// One row of a Catmull-Rom footprint.
vec4 hrow(vec4 a, vec4 b, vec4 c, vec4 d, vec4 wx) {
    precise vec4 v = wx.x * a + wx.y * b + wx.z * c + wx.w * d;
    return v;
}

float hrow1(float a, float b, float c, float d, vec4 wx) {
    precise float v = wx.x * a + wx.y * b + wx.z * c + wx.w * d;
    return v;
}

float vcubic1(float h0, float h1, float h2, float h3, vec4 wy) {
    precise float v = wy.x * h0 + wy.y * h1 + wy.z * h2 + wy.w * h3;
    return v;
}

// A source's Catmull-Rom sample, clamped; with VISIBILITY the blend is clamped instead.
vec4 resampled(vec4 v) {
#if VISIBILITY
    return v;
#else
    return clamp_premultiplied(v);
#endif
}

// The Catmull-Rom sample from its four rows.
vec4 vcubic(vec4 h0, vec4 h1, vec4 h2, vec4 h3, vec4 wy) {
    precise vec4 v = wy.x * h0 + wy.y * h1 + wy.z * h2 + wy.w * h3;
    return resampled(v);
}

// A sample's share, where it lies on the source's frame.
void take_value(float sx, float sy, float xmax, float ymax, float wt, vec4 v, inout vec4 sum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise vec4 sum2 = sum + wt * v;
    sum = sum2;
}

void take_value1(float sx, float sy, float xmax, float ymax, float wt, float v, inout float sum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise float sum2 = sum + wt * v;
    sum = sum2;
}

// Where the 4-pixel block of source s's layer k lands for target t: its tap, the texel of its
// first pixel (before the tap's fraction) and the sample row.
struct Block {
    int tap_index;
    vec2 frac;
    int x0;
    int y0;
    float sy;
};

Block block_of(uint t, uint s, uint k, uint px0, uint y) {
    Block b;
    b.tap_index = int((t * pc.sources + s) * pc.layer_count + k) * (CUBIC ? 3 : 1);
    vec4 tap = texelFetch(taps, b.tap_index);
    b.frac = tap.zw;
    b.x0 = int(px0) + int(tap.x);
    b.y0 = int(y) + int(tap.y);
    precise float sy = float(b.y0) + b.frac.y;
    b.sy = sy;
    return b;
}

// The sample column of pixel i (0..3) of a block.
float sample_x(Block b, int i) {
    precise float sx = float(b.x0 + i) + b.frac.x;
    return sx;
}

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    uint px0 = gid.x * PIX;
    if (px0 >= pc.width || gid.y >= pc.height || gid.z >= pc.targets) return;
    // Clamps, the frame test and the layer images are the sources'.
    int w = int(pc.src_width);
    int h = int(pc.src_height);
    float xmax = float(pc.src_width) - 0.5;
    float ymax = float(pc.src_height) - 0.5;
    uint px = pc.src_width * pc.src_height;
    uint t = gid.z;
    vec4 acc0 = vec4(0.0), acc1 = vec4(0.0), acc2 = vec4(0.0), acc3 = vec4(0.0);
    bool done0 = false, done1 = false, done2 = false, done3 = false;
    int range = 2 * int((t * pc.target_tiles_y + gid.y / uint(TILE)) * pc.target_tiles_x + px0 / uint(TILE));
    uint first = uint(texelFetch(layer_ranges, range).x);
    uint end = uint(texelFetch(layer_ranges, range + 1).x);
    for (uint k = first; k < end; ++k) {
        vec4 sum0 = vec4(0.0), sum1 = vec4(0.0), sum2 = vec4(0.0), sum3 = vec4(0.0);
        float ws0 = 0.0, ws1 = 0.0, ws2 = 0.0, ws3 = 0.0;
        float hid0 = 0.0, hid1 = 0.0, hid2 = 0.0, hid3 = 0.0;
        // First every source's weight, in source order, and which sources' blocks read
        // anything; then those alone. lavapipe runs a branch masked whether a lane takes it
        // or not, so skipping a block that reads only zeros saves work only as a loop's
        // iteration that no lane of the subgroup needs.
        uint todo = 0u;
        for (uint s = 0u; s < pc.sources; ++s) {
            Block b = block_of(t, s, k, px0, gid.y);
            if (b.sy < -0.5 || b.sy > ymax || sample_x(b, 3) < -0.5 || sample_x(b, 0) > xmax) {
                continue;
            }
            float wt = texelFetch(weights, int(t * pc.sources + s)).x;
            take_weight(sample_x(b, 0), b.sy, xmax, ymax, wt, ws0);
            take_weight(sample_x(b, 1), b.sy, xmax, ymax, wt, ws1);
            take_weight(sample_x(b, 2), b.sy, xmax, ymax, wt, ws2);
            take_weight(sample_x(b, 3), b.sy, xmax, ymax, wt, ws3);
            int ya = clamp(b.y0, 0, h - 1);
            uint image = s * pc.layer_count + k;
            uint row = (image * pc.tiles_y + uint(ya / TILE)) * pc.tiles_x;
            int c0 = clamp(b.x0, 0, w - 1);
            int c4 = clamp(b.x0 + 4, 0, w - 1);
            bool empty = texelFetch(tile_flags, int(row + uint(c0 / TILE))).x == 0.0
                && texelFetch(tile_flags, int(row + uint(c4 / TILE))).x == 0.0;
            if (!empty) {
                todo |= 1u << s;
            }
        }
        while (todo != 0u) {
            uint s = uint(findLSB(todo));
            todo &= todo - 1u;
            // The tap and weight fetched again: a per-source array would be dynamically indexed.
            Block b = block_of(t, s, k, px0, gid.y);
            int x0 = b.x0;
            int y0 = b.y0;
            vec2 frac = b.frac;
            float sy = b.sy;
            float sx0 = sample_x(b, 0), sx1 = sample_x(b, 1), sx2 = sample_x(b, 2), sx3 = sample_x(b, 3);
            float wt = texelFetch(weights, int(t * pc.sources + s)).x;
            int tap_index = b.tap_index;
            int c0 = clamp(x0, 0, w - 1);
            int c1 = clamp(x0 + 1, 0, w - 1);
            int c2 = clamp(x0 + 2, 0, w - 1);
            int c3 = clamp(x0 + 3, 0, w - 1);
            int c4 = clamp(x0 + 4, 0, w - 1);
            int ya = clamp(y0, 0, h - 1);
            int yb = clamp(y0 + 1, 0, h - 1);
            uint image = s * pc.layer_count + k;
            if (CUBIC && ROW) {
                vec4 wx = texelFetch(taps, tap_index + 1);
                int base = int(image * px);
                int k0 = clamp(x0 + -1, 0, w - 1);
                int k6 = clamp(x0 + 5, 0, w - 1);
                float u0, u1, u2, u3, u4, u5, u6;
                vec4 r0 = fetch(base, k0, ya, u0), r1 = fetch(base, c0, ya, u1), r2 = fetch(base, c1, ya, u2);
                vec4 r3 = fetch(base, c2, ya, u3), r4 = fetch(base, c3, ya, u4), r5 = fetch(base, c4, ya, u5);
                vec4 r6 = fetch(base, k6, ya, u6);
                take_value(sx0, sy, xmax, ymax, wt, resampled(hrow(r0, r1, r2, r3, wx)), sum0);
                take_value(sx1, sy, xmax, ymax, wt, resampled(hrow(r1, r2, r3, r4, wx)), sum1);
                take_value(sx2, sy, xmax, ymax, wt, resampled(hrow(r2, r3, r4, r5, wx)), sum2);
                take_value(sx3, sy, xmax, ymax, wt, resampled(hrow(r3, r4, r5, r6, wx)), sum3);
#if VISIBILITY
                take_value1(sx0, sy, xmax, ymax, wt, hrow1(u0, u1, u2, u3, wx), hid0);
                take_value1(sx1, sy, xmax, ymax, wt, hrow1(u1, u2, u3, u4, wx), hid1);
                take_value1(sx2, sy, xmax, ymax, wt, hrow1(u2, u3, u4, u5, wx), hid2);
                take_value1(sx3, sy, xmax, ymax, wt, hrow1(u3, u4, u5, u6, wx), hid3);
#endif
                continue;
            }
            if (CUBIC) {
                vec4 wx = texelFetch(taps, tap_index + 1);
                vec4 wy = texelFetch(taps, tap_index + 2);
                int base = int(image * px);
                int k0 = clamp(x0 + -1, 0, w - 1);
                int k1 = clamp(x0 + 0, 0, w - 1);
                int k2 = clamp(x0 + 1, 0, w - 1);
                int k3 = clamp(x0 + 2, 0, w - 1);
                int k4 = clamp(x0 + 3, 0, w - 1);
                int k5 = clamp(x0 + 4, 0, w - 1);
                int k6 = clamp(x0 + 5, 0, w - 1);
                int row0 = clamp(y0 + -1, 0, h - 1);
                int row1 = clamp(y0 + 0, 0, h - 1);
                int row2 = clamp(y0 + 1, 0, h - 1);
                int row3 = clamp(y0 + 2, 0, h - 1);
                float u00, u01, u02, u03, u04, u05, u06;
                float u10, u11, u12, u13, u14, u15, u16;
                float u20, u21, u22, u23, u24, u25, u26;
                float u30, u31, u32, u33, u34, u35, u36;
                vec4 r00 = fetch(base, k0, row0, u00), r01 = fetch(base, k1, row0, u01), r02 = fetch(base, k2, row0, u02), r03 = fetch(base, k3, row0, u03), r04 = fetch(base, k4, row0, u04), r05 = fetch(base, k5, row0, u05), r06 = fetch(base, k6, row0, u06);
                vec4 r10 = fetch(base, k0, row1, u10), r11 = fetch(base, k1, row1, u11), r12 = fetch(base, k2, row1, u12), r13 = fetch(base, k3, row1, u13), r14 = fetch(base, k4, row1, u14), r15 = fetch(base, k5, row1, u15), r16 = fetch(base, k6, row1, u16);
                vec4 r20 = fetch(base, k0, row2, u20), r21 = fetch(base, k1, row2, u21), r22 = fetch(base, k2, row2, u22), r23 = fetch(base, k3, row2, u23), r24 = fetch(base, k4, row2, u24), r25 = fetch(base, k5, row2, u25), r26 = fetch(base, k6, row2, u26);
                vec4 r30 = fetch(base, k0, row3, u30), r31 = fetch(base, k1, row3, u31), r32 = fetch(base, k2, row3, u32), r33 = fetch(base, k3, row3, u33), r34 = fetch(base, k4, row3, u34), r35 = fetch(base, k5, row3, u35), r36 = fetch(base, k6, row3, u36);
                vec4 v0 = vcubic(hrow(r00, r01, r02, r03, wx), hrow(r10, r11, r12, r13, wx), hrow(r20, r21, r22, r23, wx), hrow(r30, r31, r32, r33, wx), wy);
                vec4 v1 = vcubic(hrow(r01, r02, r03, r04, wx), hrow(r11, r12, r13, r14, wx), hrow(r21, r22, r23, r24, wx), hrow(r31, r32, r33, r34, wx), wy);
                vec4 v2 = vcubic(hrow(r02, r03, r04, r05, wx), hrow(r12, r13, r14, r15, wx), hrow(r22, r23, r24, r25, wx), hrow(r32, r33, r34, r35, wx), wy);
                vec4 v3 = vcubic(hrow(r03, r04, r05, r06, wx), hrow(r13, r14, r15, r16, wx), hrow(r23, r24, r25, r26, wx), hrow(r33, r34, r35, r36, wx), wy);
                take_value(sx0, sy, xmax, ymax, wt, v0, sum0);
                take_value(sx1, sy, xmax, ymax, wt, v1, sum1);
                take_value(sx2, sy, xmax, ymax, wt, v2, sum2);
                take_value(sx3, sy, xmax, ymax, wt, v3, sum3);
#if VISIBILITY
                take_value1(sx0, sy, xmax, ymax, wt, vcubic1(hrow1(u00, u01, u02, u03, wx), hrow1(u10, u11, u12, u13, wx), hrow1(u20, u21, u22, u23, wx), hrow1(u30, u31, u32, u33, wx), wy), hid0);
                take_value1(sx1, sy, xmax, ymax, wt, vcubic1(hrow1(u01, u02, u03, u04, wx), hrow1(u11, u12, u13, u14, wx), hrow1(u21, u22, u23, u24, wx), hrow1(u31, u32, u33, u34, wx), wy), hid1);
                take_value1(sx2, sy, xmax, ymax, wt, vcubic1(hrow1(u02, u03, u04, u05, wx), hrow1(u12, u13, u14, u15, wx), hrow1(u22, u23, u24, u25, wx), hrow1(u32, u33, u34, u35, wx), wy), hid2);
                take_value1(sx3, sy, xmax, ymax, wt, vcubic1(hrow1(u03, u04, u05, u06, wx), hrow1(u13, u14, u15, u16, wx), hrow1(u23, u24, u25, u26, wx), hrow1(u33, u34, u35, u36, wx), wy), hid3);
#endif
                continue;
            }
            int base = int(image * px);
            float ua0, ua1, ua2, ua3, ua4, ub0, ub1, ub2, ub3, ub4;
            vec4 a0 = fetch(base, c0, ya, ua0), a1 = fetch(base, c1, ya, ua1), a2 = fetch(base, c2, ya, ua2);
            vec4 a3 = fetch(base, c3, ya, ua3), a4 = fetch(base, c4, ya, ua4);
            vec4 b0 = fetch(base, c0, yb, ub0), b1 = fetch(base, c1, yb, ub1), b2 = fetch(base, c2, yb, ub2);
            vec4 b3 = fetch(base, c3, yb, ub3), b4 = fetch(base, c4, yb, ub4);
            take(sx0, sy, xmax, ymax, frac, wt, a0, a1, b0, b1, sum0);
            take(sx1, sy, xmax, ymax, frac, wt, a1, a2, b1, b2, sum1);
            take(sx2, sy, xmax, ymax, frac, wt, a2, a3, b2, b3, sum2);
            take(sx3, sy, xmax, ymax, frac, wt, a3, a4, b3, b4, sum3);
#if VISIBILITY
            take_front(sx0, sy, xmax, ymax, frac, wt, ua0, ua1, ub0, ub1, hid0);
            take_front(sx1, sy, xmax, ymax, frac, wt, ua1, ua2, ub1, ub2, hid1);
            take_front(sx2, sy, xmax, ymax, frac, wt, ua2, ua3, ub2, ub3, hid2);
            take_front(sx3, sy, xmax, ymax, frac, wt, ua3, ua4, ub3, ub4, hid3);
#endif
        }
        composite(sum0, ws0, hid0, acc0, done0);
        composite(sum1, ws1, hid1, acc1, done1);
        composite(sum2, ws2, hid2, acc2, done2);
        composite(sum3, ws3, hid3, acc3, done3);
        if (done0 && done1 && done2 && done3) {
            break;
        }
    }
    uint o = (t * pc.height + gid.y) * pc.width + px0;
    out_rgba[o] = acc0;
    if (px0 + 1u < pc.width) out_rgba[o + 1u] = acc1;
    if (px0 + 2u < pc.width) out_rgba[o + 2u] = acc2;
    if (px0 + 3u < pc.width) out_rgba[o + 3u] = acc3;
}
