// Volume storage shared by the ray caster and the macro-cell builder.
//
// Voxels are normalised u16 values (0..65535) stored as x-pairs: word (x, y, z) holds voxel x in
// its low half and voxel min(x + 1, nx - 1) in its high half, so a trilinear sample reads 4 words
// instead of 8. A volume whose every value is a multiple of 257 (an 8-bit source: u8 v
// normalises to 257 v) is stored as quads instead: word (x, y, z) holds the 8-bit values of
// (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) (clamped to the edges), so a trilinear sample
// reads 2 words, and 257 b gives back the u16 value exactly. The words are read as texels (R32_UINT texel buffers): on lavapipe a texel fetch
// is one gather, a storage-buffer load a loop over the lanes.
// A volume larger than one storage binding (maxStorageBufferRange) is split along z into up to 8
// chunks; chunk k holds slices [k*CHUNK_SLICES, k*CHUNK_SLICES + CHUNK_SLICES] (one slice of
// overlap), so the 2 z-slices a trilinear sample reads always lie in one chunk.

#include "spec_ids.glsl"
layout(constant_id = SPEC_VOLUME_CHUNKS) const uint VOLUME_CHUNKS = 1;
layout(constant_id = SPEC_VOLUME_QUADS) const bool VOLUME_QUADS = false;

layout(set = 0, binding = 0) uniform usamplerBuffer vol0;
layout(set = 0, binding = 1) uniform usamplerBuffer vol1;
layout(set = 0, binding = 2) uniform usamplerBuffer vol2;
layout(set = 0, binding = 3) uniform usamplerBuffer vol3;
layout(set = 0, binding = 4) uniform usamplerBuffer vol4;
layout(set = 0, binding = 5) uniform usamplerBuffer vol5;
layout(set = 0, binding = 6) uniform usamplerBuffer vol6;
layout(set = 0, binding = 7) uniform usamplerBuffer vol7;

const uint VOLUME_BINDINGS = 8u;

uint volume_word(uint chunk, uint word) {
    int i = int(word);
    if (VOLUME_CHUNKS == 1u) {
        return texelFetch(vol0, i).x;
    }
    switch (chunk) {
        case 0u: return texelFetch(vol0, i).x;
        case 1u: return texelFetch(vol1, i).x;
        case 2u: return texelFetch(vol2, i).x;
        case 3u: return texelFetch(vol3, i).x;
        case 4u: return texelFetch(vol4, i).x;
        case 5u: return texelFetch(vol5, i).x;
        case 6u: return texelFetch(vol6, i).x;
        default: return texelFetch(vol7, i).x;
    }
}

// The chunk that holds slice z as its first trilinear slice.
uint volume_chunk(uint z, uint chunk_slices) {
    if (VOLUME_CHUNKS == 1u) {
        return 0u;
    }
    return min(z / chunk_slices, VOLUME_CHUNKS - 1u);
}

// The u16 values of byte `b` of quad word `w`.
uint quad_value(uint w, uint b) {
    return ((w >> (8u * b)) & 0xffu) * 257u;
}

// The x-pair at (x, y, z) of the chunk, with z relative to the chunk's first slice.
uint volume_pair(uint chunk, uvec3 dims, uint x, uint y, uint z_local) {
    uint w = volume_word(chunk, (z_local * dims.y + y) * dims.x + x);
    if (VOLUME_QUADS) {
        return quad_value(w, 0u) | (quad_value(w, 1u) << 16u);
    }
    return w;
}
