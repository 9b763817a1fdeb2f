#version 460
// variants: build=MODE_BUILD
// variants: classify=MODE_CLASSIFY
//
// Macro-cell grid for empty-space skipping (after Open VKL): cells of 16^3 voxels.
// build:    per cell, the min and max voxel value over the cell plus a one-voxel border on every
//           side, so every trilinear sample whose position lies in the cell (or within rounding of
//           it) is covered. Runs once per volume.
// classify: per cell, 1 if the opacity-corrected transfer function is zero over the cell's value
//           range (widened by the table entries a sample's lookup can touch), else 0. Runs per
//           frame, so a new transfer function needs no rebuild. With an isosurface, a cell is also
//           kept when a cell of its 3x3x3 neighbourhood straddles the isovalue (min < iso <= max),
//           so the two samples that bracket any crossing both lie in kept cells.

layout(local_size_x = 64) in;

const uint CELL = 8u;

layout(push_constant) uniform Push {
    uvec4 dims;   // xyz voxel count, w = slices per chunk
    uvec4 cells;  // xyz cell count, w = transfer-function table length
    float tf_scale; // table position per u16 value: (len - 1) / 65535
    float iso;      // isovalue (u16 units) when iso_on
    uint iso_on;
} pc;

#ifdef MODE_BUILD
#include "volume.glsl"
layout(std430, set = 0, binding = 8) writeonly buffer Ranges { uvec2 ranges[]; };

void main() {
    uint c = gl_GlobalInvocationID.x;
    uint ncell = pc.cells.x * pc.cells.y * pc.cells.z;
    if (c >= ncell) return;
    uvec3 cell = uvec3(c % pc.cells.x, (c / pc.cells.x) % pc.cells.y, c / (pc.cells.x * pc.cells.y));
    uvec3 lo = uvec3(max(ivec3(cell * CELL) - 1, ivec3(0)));
    uvec3 hi = min(cell * CELL + CELL + 1u, pc.dims.xyz - 1u);
    uint vmin = 0xffffu;
    uint vmax = 0u;
    for (uint z = lo.z; z <= hi.z; ++z) {
        uint chunk = volume_chunk(z, pc.dims.w);
        uint zl = z - chunk * pc.dims.w;
        for (uint y = lo.y; y <= hi.y; ++y) {
            for (uint x = lo.x; x <= hi.x; ++x) {
                uint v = volume_pair(chunk, pc.dims.xyz, x, y, zl) & 0xffffu;
                vmin = min(vmin, v);
                vmax = max(vmax, v);
            }
        }
    }
    ranges[c] = uvec2(vmin, vmax);
}
#endif

#ifdef MODE_CLASSIFY
layout(std430, set = 0, binding = 0) readonly buffer Ranges { uvec2 ranges[]; };
// Per entry: f16 (r, g, b, a) of the entry and of the next one, as in raycast.comp.
layout(std430, set = 0, binding = 1) readonly buffer Tf { uvec4 tf[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Empty { uint empty[]; };
// The box of cells that are not empty (reset by the host to lo = ~0, hi = 0): the ray caster
// clips rays to it, so rays that miss every visible cell cost nothing.
layout(std430, set = 0, binding = 3) buffer Occupied { uint occ_lo[3]; uint occ_hi[3]; };

void main() {
    uint c = gl_GlobalInvocationID.x;
    uint ncell = pc.cells.x * pc.cells.y * pc.cells.z;
    if (c >= ncell) return;
    uvec2 r = ranges[c];
    uint cell_x = c % pc.cells.x;
    uint cell_y = (c / pc.cells.x) % pc.cells.y;
    uint cell_z = c / (pc.cells.x * pc.cells.y);
    int last = int(pc.cells.w) - 1;
    // A sample in [min, max] looks up entries floor(v * scale) and the one after; one entry of
    // margin on each side absorbs rounding of the interpolated sample value.
    int lo = clamp(int(floor(float(r.x) * pc.tf_scale)) - 1, 0, last);
    int hi = clamp(int(floor(float(r.y) * pc.tf_scale)) + 2, 0, last);
    uint is_empty = 1u;
    for (int i = lo; i <= hi; ++i) {
        if (unpackHalf2x16(tf[i].y).y > 0.0) {
            is_empty = 0u;
            break;
        }
    }
    if (is_empty == 1u && pc.iso_on != 0u) {
        uvec3 lo_c = uvec3(max(ivec3(cell_x, cell_y, cell_z) - 1, ivec3(0)));
        uvec3 hi_c = min(uvec3(cell_x, cell_y, cell_z) + 1u, pc.cells.xyz - 1u);
        for (uint z = lo_c.z; z <= hi_c.z; ++z) {
            for (uint y = lo_c.y; y <= hi_c.y; ++y) {
                for (uint x = lo_c.x; x <= hi_c.x; ++x) {
                    uvec2 n = ranges[(z * pc.cells.y + y) * pc.cells.x + x];
                    if (float(n.x) < pc.iso && pc.iso <= float(n.y)) {
                        is_empty = 0u;
                    }
                }
            }
        }
    }
    empty[c] = is_empty;
    if (is_empty == 0u) {
        atomicMin(occ_lo[0], cell_x);
        atomicMin(occ_lo[1], cell_y);
        atomicMin(occ_lo[2], cell_z);
        atomicMax(occ_hi[0], cell_x);
        atomicMax(occ_hi[1], cell_y);
        atomicMax(occ_hi[2], cell_z);
    }
}
#endif
