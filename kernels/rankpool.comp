#version 460
// variants: histogram=MODE_HISTOGRAM
// variants: pool=MODE_POOL
//
// Ranked volume images (docs/paper.md) on the device.
// histogram: one workgroup per slice along the chosen axis: its 256-bin value histogram
//            (bin = u16 value >> 8, exact integer counts) and its Shannon entropy in f32 (log2:
//            within the Vulkan precision of log2; the engine orders slices by the entropy it
//            computes in f64 from these exact counts, as the reference does).
// pool:      per pixel and sub-volume, u = sum_t w_t v_t over the sub-volume's slices in pooling
//            order, accumulated in f32 in that order, one rounded product and one rounded add per
//            slice, with v = u16 * (1/65535): bit-identical to src/rank/pooling.rs.

#extension GL_KHR_shader_subgroup_arithmetic : require

#include "volume.glsl"

layout(push_constant) uniform Push {
    uvec4 dims;   // xyz voxels, w = slices per chunk
    uvec4 slice;  // x: axis (0 = x, 1 = y, 2 = z), y: slice width, z: slice height, w: first slice
} pc;

// 1/65535 rounded to f32, given by its bits so no compiler rounds it differently.
#define INV_U16_MAX uintBitsToFloat(0x37800080u)

// Voxel value (u16) of pixel (c, r) of slice t along the axis.
uint slice_voxel(uint t, uint c, uint r) {
    uvec3 p = pc.slice.x == 2u ? uvec3(c, r, t) : (pc.slice.x == 1u ? uvec3(c, t, r) : uvec3(t, c, r));
    uint chunk = volume_chunk(p.z, pc.dims.w);
    return volume_pair(chunk, pc.dims.xyz, p.x, p.y, p.z - chunk * pc.dims.w) & 0xffffu;
}

#ifdef MODE_HISTOGRAM
layout(local_size_x = 256) in;
layout(std430, set = 0, binding = 8) writeonly buffer Hist { uint hist_out[]; };
layout(std430, set = 0, binding = 9) writeonly buffer Entropy { float entropy_out[]; };

shared uint bins[256];
shared float partial[256];

void main() {
    uint lid = gl_LocalInvocationID.x;
    uint t = pc.slice.w + gl_WorkGroupID.x;
    uint w = pc.slice.y;
    uint n = w * pc.slice.z;
    bins[lid] = 0u;
    barrier();
    for (uint p = lid; p < n; p += 256u) {
        atomicAdd(bins[slice_voxel(t, p % w, p / w) >> 8u], 1u);
    }
    barrier();
    uint count = bins[lid];
    hist_out[t * 256u + lid] = count;
    float prob = float(count) / float(n);
    float term = count > 0u ? -prob * log2(prob) : 0.0;
    float s = subgroupAdd(term);
    if (subgroupElect()) {
        partial[gl_SubgroupID] = s;
    }
    barrier();
    if (lid == 0u) {
        float h = 0.0;
        for (uint i = 0u; i < gl_NumSubgroups; ++i) {
            h += partial[i];
        }
        entropy_out[t] = max(h, 0.0);
    }
}
#endif

#ifdef MODE_POOL
layout(local_size_x = 64) in;
// Per entry: slice index, weight (f32 bits); per sub-volume: first entry, entry count.
layout(std430, set = 0, binding = 8) readonly buffer Entries { uvec2 entries[]; };
layout(std430, set = 0, binding = 9) readonly buffer Ranges { uvec2 ranges[]; };
layout(std430, set = 0, binding = 10) writeonly buffer Pooled { float pooled[]; };

void main() {
    uint p = gl_GlobalInvocationID.x;
    uint k = gl_WorkGroupID.y;
    uint w = pc.slice.y;
    uint n = w * pc.slice.z;
    if (p >= n) return;
    uint c = p % w;
    uint r = p / w;
    uvec2 range = ranges[k];
    precise float acc = 0.0;
    for (uint e = range.x; e < range.x + range.y; ++e) {
        uvec2 entry = entries[e];
        precise float v = float(slice_voxel(entry.x, c, r)) * INV_U16_MAX;
        precise float wv = uintBitsToFloat(entry.y) * v;
        acc = acc + wv;
    }
    pooled[k * n + p] = acc;
}
#endif
