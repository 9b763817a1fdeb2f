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
// An invocation takes 4 neighbouring pixels on each of ROWS rows: they share each layer's tap and
// weight, each row's 4 pixels share its tile flags, and their footprints share a block of texels:
// 5 x (ROWS + 1) bilinear, 7 x (ROWS + 3) Catmull-Rom, 7 x ROWS Catmull-Rom along a row of views.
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
// Refinement: a pixel whose composite would reach refine_alpha at layer k keeps the composite of the
// layers in front of k - 1, and its seed names k - 1 (NO_SEED elsewhere), for the ray caster to
// march the rest of its ray from slab k - 1 on (raycast.comp's SEEDED): a surface near a slab
// boundary may lie in the slab in front for the target while its sources' lies in k. A pixel
// whose composite ends between floor_alpha and refine_alpha is seeded at slab 0 from nothing:
// its ray is the plain one.
layout(constant_id = SPEC_REPROJECT_REFINE) const bool REFINE = false;
const uint NO_SEED = 0xffffffffu;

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
// [target - first_target][y][x]
layout(std430, set = 0, binding = 4) writeonly buffer Out { vec4 out_rgba[]; };
// [target][target tile y][target tile x]: the first layer and one past the last whose blocks may
// read anything (layer_tiles.comp's ranges); the other layers add exactly zero and are skipped.
layout(set = 0, binding = 5) uniform samplerBuffer layer_ranges;
#if VISIBILITY
// [source][layer][y][x]: the alpha in front of each layer texel (layer_tiles.comp's front pass).
layout(set = 0, binding = 6) uniform samplerBuffer front;
#endif
// [target - first_target][y][x]: with REFINE, the slab to resume at and the ray caster's "no
// previous sample", its ray state's layout.
layout(std430, set = 0, binding = 7) writeonly buffer Seeds { uvec2 seeds[]; };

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
    // This dispatch's targets are first_target.. (the output binding holds theirs alone: a
    // device binds at most so many bytes at a time).
    uint first_target;
    // With REFINE, the alpha at which a pixel's ray is handed to the ray caster (at most
    // early_termination).
    float refine_alpha;
    // With REFINE, the floor: a pixel whose composite ends at or above it without reaching
    // refine_alpha is ray cast whole (above 1: none).
    float floor_alpha;
} pc;

// An invocation's block: PIX pixels of a row on each of ROWS rows (src/layered/tiles.rs's BLOCK
// and BLOCK_ROWS). Each pixel's arithmetic is the same whatever ROWS is; the texel rows are
// fetched once for all the rows that read them (plain loops of constant count: [[unroll]]
// would lose the precise arithmetic).
const uint PIX = 4u;
layout(constant_id = SPEC_REPROJECT_BLOCK_ROWS) const int ROWS = 4;
const int N = 4 * ROWS;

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
// With REFINE, `before` is the accumulation in front of layer k - 1.
void composite(vec4 sum, float wsum, float hidden, uint k, vec4 before, inout vec4 acc,
        inout bool done, inout uint seed) {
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
    if (REFINE && acc2.a >= pc.refine_alpha) {
        seed = k > 0u ? k - 1u : 0u;
        acc = before;
        done = true;
        return;
    }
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

// A source's Catmull-Rom sample, clamped; with VISIBILITY the blend is clamped instead.
vec4 resampled(vec4 v) {
#if VISIBILITY
    return v;
#else
    return clamp_premultiplied(v);
#endif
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

// Where the 4-pixel blocks of source s's layer k land for target t: its tap, the texel of its
// first pixel on the first row (before the tap's fraction).
struct Block {
    int tap_index;
    vec2 frac;
    int x0;
    int y0;
};

Block block_of(uint t, uint s, uint k, uint px0, uint y) {
    Block b;
    b.tap_index = int((t * pc.sources + s) * pc.layer_count + k) * (CUBIC ? 3 : 1);
    vec4 tap = texelFetch(taps, b.tap_index);
    b.frac = tap.zw;
    b.x0 = int(px0) + int(tap.x);
    b.y0 = int(y) + int(tap.y);
    return b;
}

// The sample column of pixel i (0..3) of a block.
float sample_x(Block b, int i) {
    precise float sx = float(b.x0 + i) + b.frac.x;
    return sx;
}

// The sample row of row j of a block.
float sample_y(Block b, int j) {
    precise float sy = float(b.y0 + j) + b.frac.y;
    return sy;
}

// A Catmull-Rom sample's vertical sum, one texel row at a time in the order of
// wy.x * h0 + wy.y * h1 + wy.z * h2 + wy.w * h3: term m of it.
void vterm(int m, float wm, vec4 hr, inout vec4 v) {
    if (m == 0) {
        precise vec4 v0 = wm * hr;
        v = v0;
    } else {
        precise vec4 v1 = v + wm * hr;
        v = v1;
    }
}

void vterm1(int m, float wm, float hr, inout float v) {
    if (m == 0) {
        precise float v0 = wm * hr;
        v = v0;
    } else {
        precise float v1 = v + wm * hr;
        v = v1;
    }
}

// A bilinear sample between two rows' horizontal lerps.
vec4 vlerp(vec4 top, vec4 bot, float fy) {
    precise vec4 v = top + fy * (bot - top);
    return v;
}

float vlerp1(float top, float bot, float fy) {
    precise float v = top + fy * (bot - top);
    return v;
}

vec4 hlerp(vec4 a, vec4 b, float fx) {
    precise vec4 v = a + fx * (b - a);
    return v;
}

float hlerp1(float a, float b, float fx) {
    precise float v = a + fx * (b - a);
    return v;
}

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    uint px0 = gid.x * PIX;
    uint py0 = gid.y * uint(ROWS);
    if (px0 >= pc.width || py0 >= pc.height || gid.z >= pc.targets) return;
    // Clamps, the frame test and the layer images are the sources'.
    int w = int(pc.src_width);
    int h = int(pc.src_height);
    float xmax = float(pc.src_width) - 0.5;
    float ymax = float(pc.src_height) - 0.5;
    uint px = pc.src_width * pc.src_height;
    uint t = gid.z + pc.first_target;
    vec4 acc[N];
    bool done[N];
    uint seed[N];
    // With REFINE: the accumulation in front of the layer being composited, and of the one before.
    vec4 front1[N];
    vec4 front2[N];
    for (int i = 0; i < N; ++i) {
        acc[i] = vec4(0.0);
        seed[i] = NO_SEED;
        front1[i] = vec4(0.0);
        front2[i] = vec4(0.0);
        // Rows below the view are not stored: done from the start, for the early exit.
        done[i] = py0 + uint(i / 4) >= pc.height;
    }
    // ROWS divides TILE: the block lies in one target tile.
    int range = 2 * int((t * pc.target_tiles_y + py0 / uint(TILE)) * pc.target_tiles_x + px0 / uint(TILE));
    uint first = uint(texelFetch(layer_ranges, range).x);
    uint end = uint(texelFetch(layer_ranges, range + 1).x);
    for (uint k = first; k < end; ++k) {
        vec4 sum[N];
        float ws[N];
        float hid[N];
        for (int i = 0; i < N; ++i) {
            sum[i] = vec4(0.0);
            ws[i] = 0.0;
            hid[i] = 0.0;
        }
        // First every source's weight, in source order, and which sources' blocks read
        // anything, row by row; then those sources alone. lavapipe runs a branch masked
        // whether a lane takes it or not, so skipping a block that reads only zeros saves work
        // only as a loop's iteration that no lane of the subgroup needs.
        uint todo = 0u;
        uint live[ROWS];
        for (int j = 0; j < ROWS; ++j) {
            live[j] = 0u;
        }
        for (uint s = 0u; s < pc.sources; ++s) {
            Block b = block_of(t, s, k, px0, py0);
            if (sample_x(b, 3) < -0.5 || sample_x(b, 0) > xmax) {
                continue;
            }
            float wt = texelFetch(weights, int(t * pc.sources + s)).x;
            int c0 = clamp(b.x0, 0, w - 1);
            int c4 = clamp(b.x0 + 4, 0, w - 1);
            uint image = s * pc.layer_count + k;
            for (int j = 0; j < ROWS; ++j) {
                float sy = sample_y(b, j);
                if (sy < -0.5 || sy > ymax) {
                    continue;
                }
                for (int c = 0; c < 4; ++c) {
                    take_weight(sample_x(b, c), sy, xmax, ymax, wt, ws[4 * j + c]);
                }
                int ya = clamp(b.y0 + j, 0, h - 1);
                uint row = (image * pc.tiles_y + uint(ya / TILE)) * pc.tiles_x;
                bool empty = texelFetch(tile_flags, int(row + uint(c0 / TILE))).x == 0.0
                    && texelFetch(tile_flags, int(row + uint(c4 / TILE))).x == 0.0;
                if (!empty) {
                    live[j] |= 1u << s;
                    todo |= 1u << s;
                }
            }
        }
        while (todo != 0u) {
            uint s = uint(findLSB(todo));
            todo &= todo - 1u;
            // The tap and weight fetched again: a per-source array would be dynamically indexed.
            Block b = block_of(t, s, k, px0, py0);
            int x0 = b.x0;
            float wt = texelFetch(weights, int(t * pc.sources + s)).x;
            int base = int((s * pc.layer_count + k) * px);
            int c0 = clamp(x0, 0, w - 1);
            int c1 = clamp(x0 + 1, 0, w - 1);
            int c2 = clamp(x0 + 2, 0, w - 1);
            int c3 = clamp(x0 + 3, 0, w - 1);
            int c4 = clamp(x0 + 4, 0, w - 1);
            if (CUBIC) {
                vec4 wx = texelFetch(taps, b.tap_index + 1);
                vec4 wy = texelFetch(taps, b.tap_index + 2);
                int k0 = clamp(x0 - 1, 0, w - 1);
                int k6 = clamp(x0 + 5, 0, w - 1);
                // Each row's Catmull-Rom samples (before clamping), summed texel row by texel
                // row; along a row of views only the middle texel row counts (weights 0, 1, 0, 0).
                vec4 v[N];
#if VISIBILITY
                float vu[N];
#endif
                for (int i = 0; i < (ROW ? ROWS : ROWS + 3); ++i) {
                    int yy = clamp(b.y0 + (ROW ? i : i - 1), 0, h - 1);
                    float u0, u1, u2, u3, u4, u5, u6;
                    vec4 r0 = fetch(base, k0, yy, u0), r1 = fetch(base, c0, yy, u1), r2 = fetch(base, c1, yy, u2);
                    vec4 r3 = fetch(base, c2, yy, u3), r4 = fetch(base, c3, yy, u4), r5 = fetch(base, c4, yy, u5);
                    vec4 r6 = fetch(base, k6, yy, u6);
                    vec4 hr[4];
                    hr[0] = hrow(r0, r1, r2, r3, wx);
                    hr[1] = hrow(r1, r2, r3, r4, wx);
                    hr[2] = hrow(r2, r3, r4, r5, wx);
                    hr[3] = hrow(r3, r4, r5, r6, wx);
#if VISIBILITY
                    float hu[4];
                    hu[0] = hrow1(u0, u1, u2, u3, wx);
                    hu[1] = hrow1(u1, u2, u3, u4, wx);
                    hu[2] = hrow1(u2, u3, u4, u5, wx);
                    hu[3] = hrow1(u3, u4, u5, u6, wx);
#endif
                    for (int j = 0; j < ROWS; ++j) {
                        int m = i - j;
                        if (ROW) {
                            if (m != 0) {
                                continue;
                            }
                        } else if (m < 0 || m > 3) {
                            continue;
                        }
                        for (int c = 0; c < 4; ++c) {
                            if (ROW) {
                                v[4 * j + c] = hr[c];
                            } else {
                                vterm(m, wy[m], hr[c], v[4 * j + c]);
                            }
#if VISIBILITY
                            if (ROW) {
                                vu[4 * j + c] = hu[c];
                            } else {
                                vterm1(m, wy[m], hu[c], vu[4 * j + c]);
                            }
#endif
                        }
                    }
                }
                for (int j = 0; j < ROWS; ++j) {
                    if ((live[j] & (1u << s)) == 0u) {
                        continue;
                    }
                    float sy = sample_y(b, j);
                    for (int c = 0; c < 4; ++c) {
                        take_value(sample_x(b, c), sy, xmax, ymax, wt, resampled(v[4 * j + c]), sum[4 * j + c]);
#if VISIBILITY
                        take_value1(sample_x(b, c), sy, xmax, ymax, wt, vu[4 * j + c], hid[4 * j + c]);
#endif
                    }
                }
                continue;
            }
            // Bilinear: each texel row's horizontal lerps, the lower row of one block row and
            // the upper of the next.
            vec4 v[N];
#if VISIBILITY
            float vu[N];
#endif
            for (int i = 0; i <= ROWS; ++i) {
                int yy = clamp(b.y0 + i, 0, h - 1);
                float u0, u1, u2, u3, u4;
                vec4 a0 = fetch(base, c0, yy, u0), a1 = fetch(base, c1, yy, u1), a2 = fetch(base, c2, yy, u2);
                vec4 a3 = fetch(base, c3, yy, u3), a4 = fetch(base, c4, yy, u4);
                vec4 hl[4];
                hl[0] = hlerp(a0, a1, b.frac.x);
                hl[1] = hlerp(a1, a2, b.frac.x);
                hl[2] = hlerp(a2, a3, b.frac.x);
                hl[3] = hlerp(a3, a4, b.frac.x);
#if VISIBILITY
                float hu[4];
                hu[0] = hlerp1(u0, u1, b.frac.x);
                hu[1] = hlerp1(u1, u2, b.frac.x);
                hu[2] = hlerp1(u2, u3, b.frac.x);
                hu[3] = hlerp1(u3, u4, b.frac.x);
#endif
                for (int j = 0; j < ROWS; ++j) {
                    int m = i - j;
                    if (m < 0 || m > 1) {
                        continue;
                    }
                    for (int c = 0; c < 4; ++c) {
                        v[4 * j + c] = m == 0 ? hl[c] : vlerp(v[4 * j + c], hl[c], b.frac.y);
#if VISIBILITY
                        vu[4 * j + c] = m == 0 ? hu[c] : vlerp1(vu[4 * j + c], hu[c], b.frac.y);
#endif
                    }
                }
            }
            for (int j = 0; j < ROWS; ++j) {
                if ((live[j] & (1u << s)) == 0u) {
                    continue;
                }
                float sy = sample_y(b, j);
                for (int c = 0; c < 4; ++c) {
                    take_value(sample_x(b, c), sy, xmax, ymax, wt, v[4 * j + c], sum[4 * j + c]);
#if VISIBILITY
                    take_value1(sample_x(b, c), sy, xmax, ymax, wt, vu[4 * j + c], hid[4 * j + c]);
#endif
                }
            }
        }
        bool all = true;
        for (int i = 0; i < N; ++i) {
            if (REFINE) {
                front2[i] = front1[i];
                front1[i] = acc[i];
            }
            composite(sum[i], ws[i], hid[i], k, front2[i], acc[i], done[i], seed[i]);
            all = all && done[i];
        }
        if (all) {
            break;
        }
    }
    // The floor: a translucent remainder (a silhouette's resampled fringe, a faint structure) is
    // ray cast whole, from slab 0 and nothing in front.
    if (REFINE) {
        for (int i = 0; i < N; ++i) {
            if (seed[i] == NO_SEED && acc[i].a >= pc.floor_alpha) {
                seed[i] = 0u;
                acc[i] = vec4(0.0);
            }
        }
    }
    for (int j = 0; j < ROWS; ++j) {
        uint y = py0 + uint(j);
        if (y >= pc.height) {
            continue;
        }
        uint o = (gid.z * pc.height + y) * pc.width + px0;
        out_rgba[o] = acc[4 * j];
        if (px0 + 1u < pc.width) out_rgba[o + 1u] = acc[4 * j + 1];
        if (px0 + 2u < pc.width) out_rgba[o + 2u] = acc[4 * j + 2];
        if (px0 + 3u < pc.width) out_rgba[o + 3u] = acc[4 * j + 3];
        if (REFINE) {
            seeds[o] = uvec2(seed[4 * j], NO_SEED);
            if (px0 + 1u < pc.width) seeds[o + 1u] = uvec2(seed[4 * j + 1], NO_SEED);
            if (px0 + 2u < pc.width) seeds[o + 2u] = uvec2(seed[4 * j + 2], NO_SEED);
            if (px0 + 3u < pc.width) seeds[o + 3u] = uvec2(seed[4 * j + 3], NO_SEED);
        }
    }
}
