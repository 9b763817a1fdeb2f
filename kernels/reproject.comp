#version 460
// Layered synthesis: each target view composited front to back over the depth layers of the
// source views (raycast.comp's layered output). Layer k of source s is shifted by its constant
// parallax for the target (a tap: integer offset and fraction), sampled bilinearly, and the
// sources that cover the pixel are blended by their weights; the blended layer is composited
// under what lies in front of it, until the alpha reaches the early-termination threshold.
//
// Arithmetic contract with the Rust reference (src/layered/reproject_ref.rs): every float result
// is `precise` and computed in the order written here, so the views match bit for bit wherever
// the arithmetic is ours; the one operation Vulkan does not fix exactly is the division by the
// weight sum.

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;

const int TILE = 8;

// Inputs are texel buffers: on lavapipe a texel fetch is one gather, a storage load a loop over
// the lanes.
// [source][layer][y][x], premultiplied RGBA.
layout(set = 0, binding = 0) uniform samplerBuffer layers;
// [target][source][layer]: integer offset x, y (exact in f32), fraction x, y.
layout(set = 0, binding = 1) uniform samplerBuffer taps;
// [target][source]
layout(set = 0, binding = 2) uniform samplerBuffer weights;
// [source][layer][tile y][tile x]: 0 where a footprint with its top-left texel in the tile reads
// only zeros (layer_tiles.comp); such a footprint adds exactly zero, so its fetches are skipped.
layout(set = 0, binding = 3) uniform samplerBuffer tile_flags;
// [target][y][x]
layout(std430, set = 0, binding = 4) writeonly buffer Out { vec4 out_rgba[]; };

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint layer_count;
    uint sources;
    uint targets;
    float early_termination;
    uint tiles_x;
    uint tiles_y;
} pc;

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    if (gid.x >= pc.width || gid.y >= pc.height || gid.z >= pc.targets) return;
    int w = int(pc.width);
    int h = int(pc.height);
    float xmax = float(pc.width) - 0.5;
    float ymax = float(pc.height) - 0.5;
    uint px = pc.width * pc.height;
    uint t = gid.z;
    vec4 acc = vec4(0.0);
    for (uint k = 0u; k < pc.layer_count; ++k) {
        vec4 sum = vec4(0.0);
        float wsum = 0.0;
        for (uint s = 0u; s < pc.sources; ++s) {
            vec4 tap = texelFetch(taps, int((t * pc.sources + s) * pc.layer_count + k));
            vec2 frac = tap.zw;
            int x0 = int(gid.x) + int(tap.x);
            int y0 = int(gid.y) + int(tap.y);
            precise float sx = float(x0) + frac.x;
            precise float sy = float(y0) + frac.y;
            if (sx < -0.5 || sx > xmax || sy < -0.5 || sy > ymax) {
                continue;
            }
            float wt = texelFetch(weights, int(t * pc.sources + s)).x;
            int xa = clamp(x0, 0, w - 1);
            int xb = clamp(x0 + 1, 0, w - 1);
            int ya = clamp(y0, 0, h - 1);
            int yb = clamp(y0 + 1, 0, h - 1);
            uint image = s * pc.layer_count + k;
            uint tile = (image * pc.tiles_y + uint(ya / TILE)) * pc.tiles_x + uint(xa / TILE);
            if (texelFetch(tile_flags, int(tile)).x == 0.0) {
                precise float wsum0 = wsum + wt;
                wsum = wsum0;
                continue;
            }
            int base = int(image * px);
            vec4 t00 = texelFetch(layers, base + ya * w + xa);
            vec4 t10 = texelFetch(layers, base + ya * w + xb);
            vec4 t01 = texelFetch(layers, base + yb * w + xa);
            vec4 t11 = texelFetch(layers, base + yb * w + xb);
            precise vec4 top = t00 + frac.x * (t10 - t00);
            precise vec4 bot = t01 + frac.x * (t11 - t01);
            precise vec4 v = top + frac.y * (bot - top);
            precise vec4 sum2 = sum + wt * v;
            precise float wsum2 = wsum + wt;
            sum = sum2;
            wsum = wsum2;
        }
        if (wsum > 0.0) {
            precise float keep = 1.0 - acc.a;
            precise vec4 acc2 = acc + keep * (sum / wsum);
            acc = acc2;
            if (acc.a >= pc.early_termination) {
                break;
            }
        }
    }
    out_rgba[(t * pc.height + gid.y) * pc.width + gid.x] = acc;
}
