// Volume storage shared by the ray caster and the macro-cell builder.
//
// Voxels are normalised u16 values (0..65535) stored as x-pairs: word (x, y, z) holds voxel x in
// its low half and voxel min(x + 1, nx - 1) in its high half, so a trilinear sample reads 4 words
// instead of 8 (on lavapipe every storage load is a per-lane scalar load: loads dominate).
// A volume larger than one storage binding (maxStorageBufferRange) is split along z into up to 8
// chunks; chunk k holds slices [k*CHUNK_SLICES, k*CHUNK_SLICES + CHUNK_SLICES] (one slice of
// overlap), so the 2 z-slices a trilinear sample reads always lie in one chunk.

layout(constant_id = 10) const uint VOLUME_CHUNKS = 1;

layout(std430, set = 0, binding = 0) readonly buffer Volume0 { uint vol0[]; };
layout(std430, set = 0, binding = 1) readonly buffer Volume1 { uint vol1[]; };
layout(std430, set = 0, binding = 2) readonly buffer Volume2 { uint vol2[]; };
layout(std430, set = 0, binding = 3) readonly buffer Volume3 { uint vol3[]; };
layout(std430, set = 0, binding = 4) readonly buffer Volume4 { uint vol4[]; };
layout(std430, set = 0, binding = 5) readonly buffer Volume5 { uint vol5[]; };
layout(std430, set = 0, binding = 6) readonly buffer Volume6 { uint vol6[]; };
layout(std430, set = 0, binding = 7) readonly buffer Volume7 { uint vol7[]; };

const uint VOLUME_BINDINGS = 8u;

uint volume_word(uint chunk, uint word) {
    if (VOLUME_CHUNKS == 1u) {
        return vol0[word];
    }
    switch (chunk) {
        case 0u: return vol0[word];
        case 1u: return vol1[word];
        case 2u: return vol2[word];
        case 3u: return vol3[word];
        case 4u: return vol4[word];
        case 5u: return vol5[word];
        case 6u: return vol6[word];
        default: return vol7[word];
    }
}

// The chunk that holds slice z as its first trilinear slice.
uint volume_chunk(uint z, uint chunk_slices) {
    if (VOLUME_CHUNKS == 1u) {
        return 0u;
    }
    return min(z / chunk_slices, VOLUME_CHUNKS - 1u);
}

// The x-pair at (x, y, z) of the chunk, with z relative to the chunk's first slice.
uint volume_pair(uint chunk, uvec3 dims, uint x, uint y, uint z_local) {
    return volume_word(chunk, (z_local * dims.y + y) * dims.x + x);
}
