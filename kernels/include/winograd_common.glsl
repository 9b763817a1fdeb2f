// The push constants, V's layout and the input transform's bindings and fetch that
// kernels/winograd.comp and kernels/winograd6.comp share (src/net/gpu.rs conv_push writes the
// constants; the GEMM of winograd.comp reads the V that either file's input transform writes).

layout(push_constant) uniform Push {
    uint cin;
    uint cout;
    uint height;   // output size
    uint width;
    uint in_h;     // input tensor size (half the output's when upsampling)
    uint in_w;
    uint res_c;    // residual channels
    uint tiles_p;  // Tp: columns of V and M
    float up_sy;   // align_corners source step: (in - 1) / (out - 1)
    float up_sx;
} pc;

// V[xi][ci][t] is stored in blocks of 8 input channels x 32 columns, each block's channels one
// after the other, the blocks of 8 channels column block after column block:
// [xi][ci / 8][t / 32][ci % 8][t % 32]. A GEMM subgroup's columns then lie in one block (or,
// with more than 8 lanes, in adjacent ones), so its reads of 8 channels are contiguous, not a
// row of the whole layer apart (a page or more on a wide layer, which the CPU's prefetchers do
// not follow); the input transform's workgroups (8 channels x one block, the next workgroup the
// next block) read their 8 input planes along the rows and store runs of V that continue each
// other. Tp is a multiple of 32 (src/net/winograd.rs tiles).
uint v_index(uint xi, uint ci, uint t) {
    return (((xi * (pc.cin / 8u) + ci / 8u) * (pc.tiles_p / 32u) + t / 32u) * 8u + ci % 8u) * 32u + t % 32u;
}

#if STAGE == 0
layout(set = 0, binding = 0) uniform samplerBuffer x_in;  // 4-vectors of pixels
layout(std430, set = 0, binding = 1) writeonly buffer V { vec4 v_out[]; };

// Pixels 4 g .. 4 g + 3 of row y of a plane `groups` 4-vectors wide (g clamped into the row: a
// group outside it is fetched only for pixels the caller masks or does not use).
vec4 fetch4(uint plane, int y, int g, int groups) {
    return texelFetch(x_in, int((plane + uint(y)) * uint(groups)) + clamp(g, 0, groups - 1));
}
#endif
