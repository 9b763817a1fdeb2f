#version 460
// Layered synthesis: each target view composited front to back over the depth layers of the
// source views (raycast.comp's layered output). Layer k of source s is shifted by its constant
// parallax for the target (a tap: integer offset and fraction), sampled bilinearly, and the
// sources that cover the pixel are blended by their weights; the blended layer is composited
// under what lies in front of it, until the alpha reaches the early-termination threshold.
// The source frames may be larger than the targets' (the centre camera, widened to hold every
// view): the taps' offsets include the margin, and clamps and the frame test are the sources'.
//
// An invocation takes 4 neighbouring pixels of a row: they share each layer's tap, weight and tile
// flags, and their footprints share a block of texels: 5 x 2 bilinear, 7 x 4 Catmull-Rom, 7 x 1
// Catmull-Rom along a row.
//
// Arithmetic contract with the Rust reference (src/layered/reproject_ref.rs): every float result
// is `precise` and computed in the order written here, so the views match bit for bit wherever
// the arithmetic is ours; the one operation Vulkan does not fix exactly is the division by the
// weight sum.

#include "spec_ids.glsl"
layout(local_size_x_id = SPEC_LOCAL_X, local_size_y_id = SPEC_LOCAL_Y, local_size_z = 1) in;
// Catmull-Rom (4 x 4 texels, weights from the host) instead of bilinear resampling.
layout(constant_id = SPEC_REPROJECT_CUBIC) const bool CUBIC = false;
// Every tap's vertical fraction is 0 (a row of views with its sources on it): the Catmull-Rom
// weights along y are then (0, 1, 0, 0), the vertical sum gives its second row back exactly
// (the other rows' terms are zeros of either sign added to it), and only that row is fetched.
layout(constant_id = SPEC_REPROJECT_ROW) const bool ROW = false;

const int TILE = 8;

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

// A source's weight, where its sample lies on the frame (every such source counts, whether its
// block reads anything or only zeros).
void take_weight(float sx, float sy, float xmax, float ymax, float wt, inout float wsum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise float wsum2 = wsum + wt;
    wsum = wsum2;
}

// Composites a blended layer under the pixel's accumulation (once it is not yet opaque).
void composite(vec4 sum, float wsum, inout vec4 acc, inout bool done) {
    if (done || !(wsum > 0.0)) {
        return;
    }
    precise float keep = 1.0 - acc.a;
    precise vec4 acc2 = acc + keep * (sum / wsum);
    acc = acc2;
    if (acc.a >= pc.early_termination) {
        done = true;
    }
}

vec4 fetch(int base, int x, int y) {
    return texelFetch(layers, base + y * int(pc.src_width) + x);
}

// One row of a Catmull-Rom footprint.
vec4 hrow(vec4 a, vec4 b, vec4 c, vec4 d, vec4 wx) {
    precise vec4 v = wx.x * a + wx.y * b + wx.z * c + wx.w * d;
    return v;
}

// A resampled value clamped to [0, 1] and to premultiplied colour.
vec4 clamp_premultiplied(vec4 v) {
    v = clamp(v, vec4(0.0), vec4(1.0));
    return vec4(min(v.rgb, vec3(v.a)), v.a);
}

// The Catmull-Rom sample from its four rows.
vec4 vcubic(vec4 h0, vec4 h1, vec4 h2, vec4 h3, vec4 wy) {
    precise vec4 v = wy.x * h0 + wy.y * h1 + wy.z * h2 + wy.w * h3;
    return clamp_premultiplied(v);
}

// A sample's share, where it lies on the source's frame.
void take_value(float sx, float sy, float xmax, float ymax, float wt, vec4 v, inout vec4 sum) {
    if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
        return;
    }
    precise vec4 sum2 = sum + wt * v;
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
                vec4 r0 = fetch(base, k0, ya), r1 = fetch(base, c0, ya), r2 = fetch(base, c1, ya);
                vec4 r3 = fetch(base, c2, ya), r4 = fetch(base, c3, ya), r5 = fetch(base, c4, ya);
                vec4 r6 = fetch(base, k6, ya);
                take_value(sx0, sy, xmax, ymax, wt, clamp_premultiplied(hrow(r0, r1, r2, r3, wx)), sum0);
                take_value(sx1, sy, xmax, ymax, wt, clamp_premultiplied(hrow(r1, r2, r3, r4, wx)), sum1);
                take_value(sx2, sy, xmax, ymax, wt, clamp_premultiplied(hrow(r2, r3, r4, r5, wx)), sum2);
                take_value(sx3, sy, xmax, ymax, wt, clamp_premultiplied(hrow(r3, r4, r5, r6, wx)), sum3);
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
                vec4 r00 = fetch(base, k0, row0), r01 = fetch(base, k1, row0), r02 = fetch(base, k2, row0), r03 = fetch(base, k3, row0), r04 = fetch(base, k4, row0), r05 = fetch(base, k5, row0), r06 = fetch(base, k6, row0);
                vec4 r10 = fetch(base, k0, row1), r11 = fetch(base, k1, row1), r12 = fetch(base, k2, row1), r13 = fetch(base, k3, row1), r14 = fetch(base, k4, row1), r15 = fetch(base, k5, row1), r16 = fetch(base, k6, row1);
                vec4 r20 = fetch(base, k0, row2), r21 = fetch(base, k1, row2), r22 = fetch(base, k2, row2), r23 = fetch(base, k3, row2), r24 = fetch(base, k4, row2), r25 = fetch(base, k5, row2), r26 = fetch(base, k6, row2);
                vec4 r30 = fetch(base, k0, row3), r31 = fetch(base, k1, row3), r32 = fetch(base, k2, row3), r33 = fetch(base, k3, row3), r34 = fetch(base, k4, row3), r35 = fetch(base, k5, row3), r36 = fetch(base, k6, row3);
                vec4 v0 = vcubic(hrow(r00, r01, r02, r03, wx), hrow(r10, r11, r12, r13, wx), hrow(r20, r21, r22, r23, wx), hrow(r30, r31, r32, r33, wx), wy);
                vec4 v1 = vcubic(hrow(r01, r02, r03, r04, wx), hrow(r11, r12, r13, r14, wx), hrow(r21, r22, r23, r24, wx), hrow(r31, r32, r33, r34, wx), wy);
                vec4 v2 = vcubic(hrow(r02, r03, r04, r05, wx), hrow(r12, r13, r14, r15, wx), hrow(r22, r23, r24, r25, wx), hrow(r32, r33, r34, r35, wx), wy);
                vec4 v3 = vcubic(hrow(r03, r04, r05, r06, wx), hrow(r13, r14, r15, r16, wx), hrow(r23, r24, r25, r26, wx), hrow(r33, r34, r35, r36, wx), wy);
                take_value(sx0, sy, xmax, ymax, wt, v0, sum0);
                take_value(sx1, sy, xmax, ymax, wt, v1, sum1);
                take_value(sx2, sy, xmax, ymax, wt, v2, sum2);
                take_value(sx3, sy, xmax, ymax, wt, v3, sum3);
                continue;
            }
            int base = int(image * px);
            vec4 a0 = fetch(base, c0, ya), a1 = fetch(base, c1, ya), a2 = fetch(base, c2, ya);
            vec4 a3 = fetch(base, c3, ya), a4 = fetch(base, c4, ya);
            vec4 b0 = fetch(base, c0, yb), b1 = fetch(base, c1, yb), b2 = fetch(base, c2, yb);
            vec4 b3 = fetch(base, c3, yb), b4 = fetch(base, c4, yb);
            take(sx0, sy, xmax, ymax, frac, wt, a0, a1, b0, b1, sum0);
            take(sx1, sy, xmax, ymax, frac, wt, a1, a2, b1, b2, sum1);
            take(sx2, sy, xmax, ymax, frac, wt, a2, a3, b2, b3, sum2);
            take(sx3, sy, xmax, ymax, frac, wt, a3, a4, b3, b4, sum3);
        }
        composite(sum0, ws0, acc0, done0);
        composite(sum1, ws1, acc1, done1);
        composite(sum2, ws2, acc2, done2);
        composite(sum3, ws3, acc3, done3);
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
