#version 460
//
// The illumination volume of global illumination: per point of a grid `factor` voxels apart,
// the transmittance towards the directional light (volumetric shadow) and the ambient occlusion
// (mean transmittance over 14 directions within a short radius), as unorm16 pairs. It depends
// only on the volume, the light, the transfer function and the clipping planes, so the host
// reruns it only when one of them changes.
//
// Transmittance is the product of (1 - alpha) over samples `factor` voxels apart, with alpha
// from a table opacity-corrected for that step; clipped samples and samples outside the volume
// let light through. Arithmetic order as in the Rust twin (src/render/illumination.rs).

#include "volume.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 8) uniform usamplerBuffer tf;
layout(std430, set = 0, binding = 9) readonly buffer Params {
    uvec4 dims;     // xyz voxels, w = slices per chunk
    uvec4 grid;     // xyz grid points, w = voxels per grid step
    vec4 light;     // xyz: voxel-space step towards the light per step, w: table scale
    vec4 clip[4];   // voxel-space clipping planes, as in raycast.comp
    uvec4 control;  // x: clipping planes, y: ambient-occlusion steps, z: table length, w: max shadow steps
    vec4 cutoff;    // x: transmittance below which a shadow ray stops
} P;
layout(std430, set = 0, binding = 10) writeonly buffer Illum { uint illum[]; };

#include "sampling.glsl"

#define INV_SQRT3 uintBitsToFloat(0x3f13cd3au)
#define ONE_FOURTEENTH uintBitsToFloat(0x3d924925u)

uvec3 g_dims;
uint g_chunk_slices;
uint g_tf_last;
float g_scale;

bool outside(vec3 q) {
    return any(lessThan(q, vec3(-0.5))) || any(greaterThan(q, vec3(g_dims) - 0.5));
}

bool is_clipped(vec3 q) {
    uint n = P.control.x;
    return n > 0u && clipped(P.clip[0], q) || n > 1u && clipped(P.clip[1], q)
        || n > 2u && clipped(P.clip[2], q) || n > 3u && clipped(P.clip[3], q);
}

// Transmittance of sample q (1 outside the volume or clipped).
float transmit(vec3 q) {
    if (outside(q) || is_clipped(q)) {
        return 1.0;
    }
    precise float t = 1.0 - lookup(trilinear(q, g_dims, g_chunk_slices), g_scale, g_tf_last).a;
    return t;
}

vec3 ao_direction(uint k) {
    if (k < 6u) {
        vec3 d = vec3(0.0);
        d[k >> 1u] = (k & 1u) == 0u ? 1.0 : -1.0;
        return d;
    }
    uint m = k - 6u;
    return vec3((m & 1u) == 0u ? INV_SQRT3 : -INV_SQRT3,
                (m & 2u) == 0u ? INV_SQRT3 : -INV_SQRT3,
                (m & 4u) == 0u ? INV_SQRT3 : -INV_SQRT3);
}

void main() {
    uint g = gl_GlobalInvocationID.x;
    uvec3 n = P.grid.xyz;
    if (g >= n.x * n.y * n.z) return;
    g_dims = P.dims.xyz;
    g_chunk_slices = P.dims.w;
    g_tf_last = P.control.z - 2u;
    g_scale = P.light.w;
    uvec3 gp = uvec3(g % n.x, (g / n.x) % n.y, g / (n.x * n.y));
    vec3 p = vec3(gp * P.grid.w);

    float cutoff = P.cutoff.x;
    precise float shadow = 1.0;
    for (uint k = 1u; k <= P.control.w && shadow >= cutoff; ++k) {
        precise vec3 q = p + float(k) * P.light.xyz;
        if (outside(q)) break;
        shadow = shadow * transmit(q);
    }

    precise float ao_sum = 0.0;
    float step = float(P.grid.w);
    for (uint k = 0u; k < 14u; ++k) {
        vec3 dir = ao_direction(k);
        precise float t = 1.0;
        for (uint s = 1u; s <= P.control.y; ++s) {
            precise vec3 q = p + (float(s) * step) * dir;
            t = t * transmit(q);
        }
        ao_sum = ao_sum + t;
    }
    precise float ao = ao_sum * ONE_FOURTEENTH;
    precise float su = shadow * 65535.0 + 0.5;
    precise float au = ao * 65535.0 + 0.5;
    illum[g] = min(uint(su), 0xffffu) | (min(uint(au), 0xffffu) << 16u);
}
