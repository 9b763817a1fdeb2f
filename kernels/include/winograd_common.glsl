// The push constants, the layouts of V and M, and the input transform's bindings and fetch that
// kernels/winograd.comp and kernels/winograd6.comp share (src/net/gpu.rs conv_push writes the
// constants; the GEMM of winograd.comp reads the V that either file's input transform writes,
// and either file's output transform the M it writes).

#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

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

// V[xi][ci][t] is stored in blocks of 8 input channels x 32 columns, the blocks of 8 channels
// column block after column block, and in a block the channels in pairs with a pair's 4-column
// groups side by side: [xi][ci / 8][t / 32][ci % 8 / 2][t % 32 / 4][ci % 2][t % 4]. A GEMM
// subgroup's columns then lie in one block (or, with more than 8 lanes, in adjacent ones), so
// its reads of 8 channels are 1 KB in one piece, not a row of the whole layer apart (a page or
// more on a wide layer, which the CPU's prefetchers do not follow); the input transform's
// workgroups (8 channels x one block, the next workgroup the next block) read their 8 input
// planes along the rows and store runs of V that continue each other, a lane's 4 columns of 2
// channels (8 floats) in one store: on lavapipe a store is a loop over the lanes, and a u64vec4
// store moves 32 bytes a lane per iteration against a vec4's 16. Tp is a multiple of 32
// (src/net/winograd.rs tiles).
uint v_index(uint xi, uint ci, uint t) {
    uint block = (xi * (pc.cin / 8u) + ci / 8u) * (pc.tiles_p / 32u) + t / 32u;
    return (((block * 4u + ci % 8u / 2u) * 8u + t % 32u / 4u) * 2u + ci % 2u) * 4u + t % 4u;
}

// M[xi][co][t] is stored in pairs of output channels with a pair's 4-column groups side by side,
// [xi][co / 2][t / 4][co % 2][t % 4], so that the GEMM stores a lane's 4 columns of 2 channels
// in one u64vec4 (store_v's reason) and the output transform fetches a channel's 4 columns as
// one 4-vector.
uint m_index(uint xi, uint co, uint t) {
    return (((xi * (pc.cout / 2u) + co / 2u) * (pc.tiles_p / 4u) + t / 4u) * 2u + co % 2u) * 4u + t % 4u;
}

// A 4-vector's bits as one u64vec2, in memory order.
u64vec2 pack4(vec4 a) {
    uvec4 x = floatBitsToUint(a);
    return u64vec2(packUint2x32(x.xy), packUint2x32(x.zw));
}

// Two 4-vectors' bits as one u64vec4: a's then b's, in memory order.
u64vec4 pack8(vec4 a, vec4 b) {
    return u64vec4(pack4(a), pack4(b));
}

#if STAGE == 0
layout(set = 0, binding = 0) uniform samplerBuffer x_in;  // 4-vectors of pixels
#if LANE_CHANNELS == 2
layout(std430, set = 0, binding = 1) writeonly buffer V { u64vec4 v_out[]; };

// V at position xi of channels ci (even: a) and ci + 1 (b) for the 4 columns from t0 (a
// multiple of 4).
void store_v(uint xi, uint ci, uint t0, vec4 a, vec4 b) {
    v_out[v_index(xi, ci, t0) / 8u] = pack8(a, b);
}
#else
layout(std430, set = 0, binding = 1) writeonly buffer V { u64vec2 v_out[]; };

// V at position xi of channel ci for the 4 columns from t0 (a multiple of 4).
void store_v(uint xi, uint ci, uint t0, vec4 a) {
    v_out[v_index(xi, ci, t0) / 4u] = pack4(a);
}
#endif

// Pixels 4 g .. 4 g + 3 of row y of a plane `groups` 4-vectors wide (g clamped into the row: a
// group outside it is fetched only for pixels the caller masks or does not use).
vec4 fetch4(uint plane, int y, int g, int groups) {
    return texelFetch(x_in, int((plane + uint(y)) * uint(groups)) + clamp(g, 0, groups - 1));
}
#endif
