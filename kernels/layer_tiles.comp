#version 460
// variants: flags=MODE:0
// variants: ranges=MODE:1
// variants: front=MODE:2
//
// flags: which tiles of each source layer hold anything, for the reprojection to skip the rest.
// Flag (tile t of layer l) is 1 when any pixel of the block from `before` pixels before t's corner
// to TILE + `after` pixels after it (clamped to the image) is non-zero in any channel. Bilinear
// resampling uses (0, 1): a footprint whose top-left texel lies in t reads only that block, so a 0
// flag means it reads zeros only; Catmull-Rom uses (1, 2).
// Twin: `layer_tile_flags` in src/layered/tiles.rs.
//
// front: per source pixel and layer, the alpha of the source's slabs in front of the layer,
// composited in order (0 for the first layer).
// Twin: `layer_front_alpha` in src/layered/tiles.rs.
//
// ranges: per target view and TILE x TILE tile of it, the first and one past the last layer in
// which some source's flags are set where the tile's 4-pixel blocks look (reproject.comp's test:
// the tiles of the clamped top-left texels of a block's first and fifth pixel on its row). The
// reprojection runs its layer loop over that range alone: every other layer blends only empty
// or off-frame blocks, adds exactly zero and leaves the pixels as they were.
// Twin: `layer_ranges` in src/layered/tiles.rs.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

const int TILE = 8;

#if MODE == 1
// [source][layer][tile y][tile x], 0 or 1 (the flags pass).
layout(set = 0, binding = 0) uniform samplerBuffer tile_flags;
// [target][source][layer]: the reprojection's taps, `tap_stride` texels each (offset x, y first).
layout(set = 0, binding = 1) uniform samplerBuffer taps;
// [target][target tile y][target tile x]: first layer, one past the last (0, 0: none).
layout(std430, set = 0, binding = 2) writeonly buffer Ranges { vec2 ranges[]; };

layout(push_constant) uniform Push {
    uint src_width;
    uint src_height;
    uint tiles_x;        // the sources' tiles
    uint tiles_y;
    uint target_tiles_x;
    uint target_tiles_y;
    uint targets;
    uint sources;
    uint layer_count;
    uint tap_stride;
} pc;

bool flag(uint image, int x, int y) {
    return texelFetch(tile_flags, int((image * pc.tiles_y + uint(y / TILE)) * pc.tiles_x + uint(x / TILE))).x != 0.0;
}

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    if (gid.x >= pc.target_tiles_x || gid.y >= pc.target_tiles_y || gid.z >= pc.targets) return;
    int w = int(pc.src_width);
    int h = int(pc.src_height);
    int tx = int(gid.x) * TILE;
    int ty = int(gid.y) * TILE;
    uint first = 0u, end = 0u;
    for (uint k = 0u; k < pc.layer_count; ++k) {
        bool any_set = false;
        for (uint s = 0u; s < pc.sources && !any_set; ++s) {
            vec4 tap = texelFetch(taps, int(((gid.z * pc.sources + s) * pc.layer_count + k) * pc.tap_stride));
            // The blocks' first pixels lie at tx and tx + 4, their fifth at most 8 further; their
            // rows from ty to ty + TILE - 1. Clamping is monotone: the span's ends bound the tiles.
            int xa = clamp(tx + int(tap.x), 0, w - 1);
            int xb = clamp(tx + TILE + int(tap.x), 0, w - 1);
            int ya = clamp(ty + int(tap.y), 0, h - 1);
            int yb = clamp(ty + TILE - 1 + int(tap.y), 0, h - 1);
            uint image = s * pc.layer_count + k;
            any_set = flag(image, xa, ya) || flag(image, xb, ya) || flag(image, xa, yb)
                || flag(image, xb, yb);
        }
        if (any_set) {
            if (end == 0u) {
                first = k;
            }
            end = k + 1u;
        }
    }
    ranges[(gid.z * pc.target_tiles_y + gid.y) * pc.target_tiles_x + gid.x] = vec2(first, end);
}
#elif MODE == 2

// [source][layer][y][x], premultiplied RGBA.
layout(set = 0, binding = 0) uniform samplerBuffer layers;
// [source][layer][y][x]
layout(std430, set = 0, binding = 1) writeonly buffer Front { float front[]; };

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint sources;
    uint layer_count;
} pc;

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    if (gid.x >= pc.width || gid.y >= pc.height || gid.z >= pc.sources) return;
    uint px = pc.width * pc.height;
    uint p = gid.y * pc.width + gid.x;
    float u = 0.0;
    for (uint k = 0u; k < pc.layer_count; ++k) {
        uint i = (gid.z * pc.layer_count + k) * px + p;
        front[i] = u;
        precise float u2 = u + (1.0 - u) * texelFetch(layers, int(i)).a;
        u = u2;
    }
}
#else

// [layer image][y][x], premultiplied RGBA.
layout(set = 0, binding = 0) uniform samplerBuffer layers;
// [layer image][tile y][tile x], 0 or 1.
layout(std430, set = 0, binding = 1) writeonly buffer Flags { float flags[]; };

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint tiles_x;
    uint tiles_y;
    uint images;
    uint before;
    uint after;
} pc;

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    if (gid.x >= pc.tiles_x || gid.y >= pc.tiles_y || gid.z >= pc.images) return;
    int w = int(pc.width);
    int h = int(pc.height);
    int base = int(gid.z * pc.width * pc.height);
    int x0 = max(int(gid.x) * TILE - int(pc.before), 0);
    int y0 = max(int(gid.y) * TILE - int(pc.before), 0);
    int x1 = min(int(gid.x) * TILE + TILE - 1 + int(pc.after), w - 1);
    int y1 = min(int(gid.y) * TILE + TILE - 1 + int(pc.after), h - 1);
    bool any_set = false;
    for (int y = y0; y <= y1 && !any_set; ++y) {
        for (int x = x0; x <= x1; ++x) {
            if (any(notEqual(texelFetch(layers, base + y * w + x), vec4(0.0)))) {
                any_set = true;
            }
        }
    }
    flags[(gid.z * pc.tiles_y + gid.y) * pc.tiles_x + gid.x] = any_set ? 1.0 : 0.0;
}
#endif
