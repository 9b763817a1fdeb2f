#version 460
//
// A quilt from views on the device: each pixel of the quilt image (RGBA8, top row first) is its
// tile's view's pixel, composited over black (premultiplied colour as it is) and rounded to 8
// bits, opaque. Tile 0 is the bottom-left one; tiles run left to right, then upwards, and
// `view_order` names the view in each. Twin: `Quilt::fill` in src/lightfield/quilt.rs, which
// rounds as lightfield's `to_u8`: min(max(c, 0), 1) * 255 + 0.5, truncated.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

// [view][y][x], premultiplied RGBA.
layout(set = 0, binding = 0) uniform samplerBuffer views;
// The view in each tile (a texel fetch: on lavapipe a storage load is a loop over the lanes).
layout(set = 0, binding = 1) uniform usamplerBuffer view_order;
// The quilt image, one RGBA8 pixel a word (R in the low byte), 4 pixels a store: the quilt's
// width is a multiple of 4 (QuiltCompositor checks), so 4 pixels of a row lie in one store.
layout(std430, set = 0, binding = 2) writeonly buffer Quilt { uvec4 quilt[]; };

layout(push_constant) uniform Push {
    uint tile_width;
    uint tile_height;
    uint columns;
    uint rows;
} pc;

uint to_u8(float c) {
    precise float v = clamp(c, 0.0, 1.0) * 255.0 + 0.5;
    return uint(v);
}

// Quilt pixel (qx, qy) as a word.
uint quilt_pixel(uint qx, uint qy) {
    uint column = qx / pc.tile_width;
    uint row_from_top = qy / pc.tile_height;
    uint tile = (pc.rows - 1u - row_from_top) * pc.columns + column;
    uint x = qx - column * pc.tile_width;
    uint y = qy - row_from_top * pc.tile_height;
    uint v = texelFetch(view_order, int(tile)).x;
    vec4 p = texelFetch(views, int((v * pc.tile_height + y) * pc.tile_width + x));
    return to_u8(p.r) | to_u8(p.g) << 8u | to_u8(p.b) << 16u | 255u << 24u;
}

void main() {
    uint width = pc.columns * pc.tile_width;
    uint qx = gl_GlobalInvocationID.x * 4u;
    uint qy = gl_GlobalInvocationID.y;
    if (qx >= width || qy >= pc.rows * pc.tile_height) return;
    quilt[(qy * width + qx) / 4u] = uvec4(quilt_pixel(qx, qy), quilt_pixel(qx + 1u, qy),
                                          quilt_pixel(qx + 2u, qy), quilt_pixel(qx + 3u, qy));
}
