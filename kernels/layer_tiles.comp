#version 460
// Which tiles of each source layer hold anything, for the reprojection to skip the rest. Flag
// (tile t of layer l) is 1 when any pixel of the block from `before` pixels before t's corner to
// TILE + `after` pixels after it (clamped to the image) is non-zero in any channel. Bilinear
// resampling uses (0, 1): a footprint whose top-left texel lies in t reads only that block, so a 0
// flag means it reads zeros only; Catmull-Rom uses (1, 2).
// Twin: `layer_tile_flags` in src/layered/tiles.rs.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

const int TILE = 8;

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
