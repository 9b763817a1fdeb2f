// Volume storage shared by the ray caster and the macro-cell builder.
//
// Voxels are normalised u16 values (0..65535), two per 32-bit word, x fastest. A volume larger than
// one storage binding (maxStorageBufferRange) is split along z into up to 4 chunks; chunk k holds
// slices [k*CHUNK_SLICES, k*CHUNK_SLICES + CHUNK_SLICES] (one slice of overlap), so the 2 z-slices a
// trilinear sample reads always lie in one chunk.

layout(constant_id = 10) const uint VOLUME_CHUNKS = 1;

layout(std430, set = 0, binding = 0) readonly buffer Volume0 { uint vol0[]; };
layout(std430, set = 0, binding = 1) readonly buffer Volume1 { uint vol1[]; };
layout(std430, set = 0, binding = 2) readonly buffer Volume2 { uint vol2[]; };
layout(std430, set = 0, binding = 3) readonly buffer Volume3 { uint vol3[]; };

uint volume_word(uint chunk, uint word) {
    if (VOLUME_CHUNKS == 1u) {
        return vol0[word];
    }
    switch (chunk) {
        case 0u: return vol0[word];
        case 1u: return vol1[word];
        case 2u: return vol2[word];
        default: return vol3[word];
    }
}

// The chunk that holds slice z as its first trilinear slice.
uint volume_chunk(uint z, uint chunk_slices) {
    return min(z / chunk_slices, VOLUME_CHUNKS - 1u);
}

// Voxel (x, y, z) of the chunk, with z relative to the chunk's first slice.
uint volume_voxel(uint chunk, uvec3 dims, uint x, uint y, uint z_local) {
    uint e = (z_local * dims.y + y) * dims.x + x;
    uint w = volume_word(chunk, e >> 1u);
    return (e & 1u) != 0u ? (w >> 16u) : (w & 0xffffu);
}
