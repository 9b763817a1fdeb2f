// Trilinear volume samples and transfer-function lookups, shared by the ray caster and the
// illumination pass. The including file declares `tf` (a usamplerBuffer of RGBA32UI entries: f16
// RGBA of an entry and of the next) before including this, after volume.glsl. Every float result
// is `precise` and computed in the order the Rust twins (src/render/sampling.rs) follow.

// Trilinear sample (u16 units) at voxel position p, clamped to the edge voxels.
float trilinear(vec3 p, uvec3 dims, uint chunk_slices) {
    precise vec3 pc_ = clamp(p, vec3(0.0), vec3(dims - 1u));
    precise vec3 p0 = floor(pc_);
    precise vec3 f = pc_ - p0;
    uvec3 i0 = uvec3(p0);
    uvec3 i1 = min(i0 + 1u, dims - 1u); // x+1 comes with the pair
    uint chunk = volume_chunk(i0.z, chunk_slices);
    uint z0 = i0.z - chunk * chunk_slices;
    uint z1 = i1.z - chunk * chunk_slices;
    uint w00_index = (z0 * dims.y + i0.y) * dims.x + i0.x;
    uint dy = (i1.y - i0.y) * dims.x;
    uint dz = (z1 - z0) * dims.x * dims.y;
    float v000, v100, v010, v110, v001, v101, v011, v111;
    if (VOLUME_QUADS) {
        // One word per z-slice holds the whole 2 x 2 footprint (y + 1 clamped in the word).
        uint q0 = volume_word(chunk, w00_index);
        uint q1 = volume_word(chunk, w00_index + dz);
        v000 = float(quad_value(q0, 0u)); v100 = float(quad_value(q0, 1u));
        v010 = float(quad_value(q0, 2u)); v110 = float(quad_value(q0, 3u));
        v001 = float(quad_value(q1, 0u)); v101 = float(quad_value(q1, 1u));
        v011 = float(quad_value(q1, 2u)); v111 = float(quad_value(q1, 3u));
    } else {
        uint w00 = volume_word(chunk, w00_index);
        uint w10 = volume_word(chunk, w00_index + dy);
        uint w01 = volume_word(chunk, w00_index + dz);
        uint w11 = volume_word(chunk, w00_index + dz + dy);
        v000 = float(w00 & 0xffffu); v100 = float(w00 >> 16u);
        v010 = float(w10 & 0xffffu); v110 = float(w10 >> 16u);
        v001 = float(w01 & 0xffffu); v101 = float(w01 >> 16u);
        v011 = float(w11 & 0xffffu); v111 = float(w11 >> 16u);
    }
    precise float c00 = v000 + f.x * (v100 - v000);
    precise float c10 = v010 + f.x * (v110 - v010);
    precise float c01 = v001 + f.x * (v101 - v001);
    precise float c11 = v011 + f.x * (v111 - v011);
    precise float c0 = c00 + f.y * (c10 - c00);
    precise float c1 = c01 + f.y * (c11 - c01);
    precise float c = c0 + f.z * (c1 - c0);
    return c;
}

// Opacity-corrected RGBA of a sample value, linear between table entries (`last` is the index
// of the last entry that has a next one).
vec4 lookup(float s, float scale, uint last) {
    precise float x = s * scale;
    uint i = min(uint(x), last);
    precise float f = x - float(i);
    uvec4 e = texelFetch(tf, int(i));
    vec4 a = vec4(unpackHalf2x16(e.x), unpackHalf2x16(e.y));
    vec4 b = vec4(unpackHalf2x16(e.z), unpackHalf2x16(e.w));
    precise vec4 r = a + f * (b - a);
    return r;
}

// Whether sample p lies on the far side of a clipping plane (voxel space: kept where
// dot(xyz, p) <= w).
bool clipped(vec4 plane, vec3 p) {
    precise float e = plane.x * p.x + plane.y * p.y + plane.z * p.z;
    return e > plane.w;
}
