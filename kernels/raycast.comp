#version 460
// variants: skip=SKIP:1 noskip=SKIP:0
//
// Front-to-back ray caster for the views of a light-field rig, with empty-space skipping over the
// macro-cell grid (SKIP=1) or plain marching (SKIP=0).
//
// Arithmetic contract with the Rust reference (src/render/raycast_ref.rs): every float result is
// `precise` (no contraction into FMA, no reassociation) and computed in the order written here.
// Sample i of a ray lies at t_i = (i + jitter) * dt from the camera; skipping only changes which
// samples are visited, and a skipped sample has alpha exactly 0, so SKIP=1 and SKIP=0 give
// bit-identical images. The only operations the Vulkan spec does not fix exactly are the
// ray-direction normalisation (sqrt, division) and the slab test (division).
//
// A ray may need more iterations than the driver allows one loop (lavapipe: 65,534); the loop runs at
// most BUDGET iterations per dispatch and keeps its state in `next_sample`, and the host dispatches
// again until every ray is done.

#include "volume.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;

const uint CELL = 8u;
layout(constant_id = 12) const uint CLIP_PLANES = 0u; // 0..4
layout(constant_id = 13) const bool SHADING = false;   // Blinn-Phong from central differences
const uint DONE = 0xffffffffu;
const float BIG = 3.0e38;

struct ViewParams {
    vec4 origin;   // camera position, world (mm, volume centre at 0)
    vec4 shift;    // xy: image-plane shift (convergence plane), z: grid index
};

layout(std430, set = 0, binding = 8) readonly buffer Empty { uint cell_empty[]; };
// Per entry: f16 (r, g, b, a) of the entry and of the next one, so a lookup is one 16-byte load.
layout(std430, set = 0, binding = 9) readonly buffer Tf { uvec4 tf[]; };
layout(std430, set = 0, binding = 10) readonly buffer Params {
    uvec4 dims;        // xyz voxels, w = slices per chunk
    uvec4 cells;       // xyz macro cells, w = transfer-function table length
    uvec4 image;       // width, height, views in this dispatch, jitter seed
    uvec4 control;     // x: iteration budget per dispatch, y: jitter on, z: clipping planes, w: shading on
    vec4 inv_spacing;  // voxels per mm
    vec4 center;       // voxel coordinates of the world origin
    vec4 forward;      // camera basis, world
    vec4 right;
    vec4 up;
    vec4 lens;         // x: tan(fov_x/2), y: tan(fov_y/2), z: 2/width, w: 2/height
    vec4 march;        // x: dt (mm), y: 1/dt, z: early-termination alpha, w: table scale
    vec4 clip[4];      // voxel-space clipping planes: a sample p is kept where dot(xyz, p) <= w
    vec4 light;        // xyz: unit direction towards the light (world)
    vec4 phong;        // ambient, diffuse, specular, shininess
    ViewParams views[36];
} P;
layout(std430, set = 0, binding = 11) buffer Out { vec4 out_rgba[]; };
layout(std430, set = 0, binding = 12) buffer State { uint next_sample[]; };
// The box of cells that are not empty, from the classification (macrocell.comp).
layout(std430, set = 0, binding = 13) readonly buffer Occupied { uint occ_lo[3]; uint occ_hi[3]; };

layout(push_constant) uniform Push { uint first_pass; } pc;

// Parameters the march loop uses, copied out of the storage buffer once per invocation: on
// lavapipe every storage load in the loop would otherwise be repeated per iteration.
uvec3 g_dims;
uint g_chunk_slices;
ivec3 g_cells;
uint g_tf_last;
float g_dt;
float g_inv_dt;
float g_scale;

// Whether sample p lies on the far side of a clipping plane.
bool clipped(vec4 plane, vec3 p) {
    precise float e = plane.x * p.x + plane.y * p.y + plane.z * p.z;
    return e > plane.w;
}

uint hash(uint x) {
    x ^= x >> 16u; x *= 0x7feb352du;
    x ^= x >> 15u; x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// Trilinear sample (u16 units) at voxel position p, clamped to the edge voxels.
float sample_volume(vec3 p) {
    precise vec3 pc_ = clamp(p, vec3(0.0), vec3(g_dims - 1u));
    precise vec3 p0 = floor(pc_);
    precise vec3 f = pc_ - p0;
    uvec3 i0 = uvec3(p0);
    uvec3 i1 = min(i0 + 1u, g_dims - 1u); // x+1 comes with the pair
    uint chunk = volume_chunk(i0.z, g_chunk_slices);
    uint z0 = i0.z - chunk * g_chunk_slices;
    uint z1 = i1.z - chunk * g_chunk_slices;
    uint w00_index = (z0 * g_dims.y + i0.y) * g_dims.x + i0.x;
    uint dy = (i1.y - i0.y) * g_dims.x;
    uint dz = (z1 - z0) * g_dims.x * g_dims.y;
    uint w00 = volume_word(chunk, w00_index);
    uint w10 = volume_word(chunk, w00_index + dy);
    uint w01 = volume_word(chunk, w00_index + dz);
    uint w11 = volume_word(chunk, w00_index + dz + dy);
    float v000 = float(w00 & 0xffffu), v100 = float(w00 >> 16u);
    float v010 = float(w10 & 0xffffu), v110 = float(w10 >> 16u);
    float v001 = float(w01 & 0xffffu), v101 = float(w01 >> 16u);
    float v011 = float(w11 & 0xffffu), v111 = float(w11 >> 16u);
    precise float c00 = v000 + f.x * (v100 - v000);
    precise float c10 = v010 + f.x * (v110 - v010);
    precise float c01 = v001 + f.x * (v101 - v001);
    precise float c11 = v011 + f.x * (v111 - v011);
    precise float c0 = c00 + f.y * (c10 - c00);
    precise float c1 = c01 + f.y * (c11 - c01);
    precise float c = c0 + f.z * (c1 - c0);
    return c;
}

// Opacity-corrected RGBA of a sample value, linear between table entries.
vec4 classify(float s) {
    precise float x = s * g_scale;
    uint i = min(uint(x), g_tf_last);
    precise float f = x - float(i);
    uvec4 e = tf[i];
    vec4 a = vec4(unpackHalf2x16(e.x), unpackHalf2x16(e.y));
    vec4 b = vec4(unpackHalf2x16(e.z), unpackHalf2x16(e.w));
    precise vec4 r = a + f * (b - a);
    return r;
}

float sample_t(uint i, float jitter) {
    precise float t = (float(i) + jitter) * g_dt;
    return t;
}

vec3 sample_pos(vec3 o, vec3 d, float t) {
    precise vec3 p = o + t * d;
    return p;
}

// The first sample index whose t is at least t_min.
uint first_sample_at(float t_min, float jitter) {
    precise float g = t_min * g_inv_dt - jitter;
    uint i = uint(max(ceil(g), 0.0));
    if (i > 0u && sample_t(i - 1u, jitter) >= t_min) i -= 1u;
    if (sample_t(i, jitter) < t_min) i += 1u;
    return i;
}

bool is_empty(ivec3 c) {
    return cell_empty[(c.z * g_cells.y + c.y) * g_cells.x + c.x] != 0u;
}

ivec3 cell_of(vec3 p) {
    return clamp(ivec3(floor(p / float(CELL))), ivec3(0), g_cells - 1);
}

// Ray parameter where the ray leaves cell c along axis a (BIG where it never does). Written
// without a loop: lavapipe counts the iterations of nested loops against one limit.
float axis_exit(int c, int a, float o, float inv_d, bool moving, int stp) {
    int plane = stp > 0 ? c + 1 : c;
    bool inside = stp > 0 ? c + 1 < g_cells[a] : c > 0;
    precise float t = (float(plane * int(CELL)) - o) * inv_d;
    return (moving && inside) ? t : BIG;
}

vec3 cell_exits(ivec3 c, vec3 o, vec3 inv_d, bvec3 moving, ivec3 stp) {
    return vec3(axis_exit(c.x, 0, o.x, inv_d.x, moving.x, stp.x),
                axis_exit(c.y, 1, o.y, inv_d.y, moving.y, stp.y),
                axis_exit(c.z, 2, o.z, inv_d.z, moving.z, stp.z));
}

// Blinn-Phong shading of a sample's colour with the normal from central differences of the
// volume (world units); a zero gradient (flat region) leaves the colour unshaded.
vec3 shade(vec3 rgb, vec3 p, vec3 to_eye, vec3 half_vec) {
    precise float gx = sample_volume(p + vec3(1.0, 0.0, 0.0)) - sample_volume(p - vec3(1.0, 0.0, 0.0));
    precise float gy = sample_volume(p + vec3(0.0, 1.0, 0.0)) - sample_volume(p - vec3(0.0, 1.0, 0.0));
    precise float gz = sample_volume(p + vec3(0.0, 0.0, 1.0)) - sample_volume(p - vec3(0.0, 0.0, 1.0));
    precise vec3 g = vec3(gx, gy, gz) * P.inv_spacing.xyz;
    precise float g2 = g.x * g.x + g.y * g.y + g.z * g.z;
    if (g2 == 0.0) {
        return rgb;
    }
    precise vec3 n = g / sqrt(g2);
    precise float facing = n.x * to_eye.x + n.y * to_eye.y + n.z * to_eye.z;
    if (facing < 0.0) {
        n = -n;
    }
    precise float nl = max(n.x * P.light.x + n.y * P.light.y + n.z * P.light.z, 0.0);
    precise float nh = max(n.x * half_vec.x + n.y * half_vec.y + n.z * half_vec.z, 0.0);
    float spec = nh > 0.0 ? pow(nh, P.phong.w) : 0.0;
    precise vec3 c = rgb * (P.phong.x + P.phong.y * nl) + P.phong.z * spec;
    return min(c, vec3(1.0));
}

void main() {
    uvec3 gid = gl_GlobalInvocationID;
    uint width = P.image.x;
    uint height = P.image.y;
    if (gid.x >= width || gid.y >= height || gid.z >= P.image.z) return;
    uint pix = (gid.z * height + gid.y) * width + gid.x;
    if (pc.first_pass == 0u && next_sample[pix] == DONE) return;
    g_dims = P.dims.xyz;
    g_chunk_slices = P.dims.w;
    g_cells = ivec3(P.cells.xyz);
    g_tf_last = P.cells.w - 2u;
    g_dt = P.march.x;
    g_inv_dt = P.march.y;
    g_scale = P.march.w;

    ViewParams view = P.views[gid.z];
    precise float u = ((float(gid.x) + 0.5) * P.lens.z - 1.0) * P.lens.x + view.shift.x;
    precise float v = (1.0 - (float(gid.y) + 0.5) * P.lens.w) * P.lens.y + view.shift.y;
    precise vec3 dw = P.forward.xyz + u * P.right.xyz + v * P.up.xyz;
    precise float len2 = dw.x * dw.x + dw.y * dw.y + dw.z * dw.z;
    precise float len = sqrt(len2);
    precise vec3 dn = dw / len;
    // Shading: the direction to the eye and the Blinn-Phong half vector, per ray.
    vec3 to_eye = vec3(0.0);
    vec3 half_vec = vec3(0.0);
    if (SHADING) {
        to_eye = -dn;
        precise vec3 hs = P.light.xyz + to_eye;
        precise float hl = sqrt(hs.x * hs.x + hs.y * hs.y + hs.z * hs.z);
        half_vec = hl > 0.0 ? hs / hl : vec3(0.0);
    }
    precise vec3 d = dn * P.inv_spacing.xyz;
    precise vec3 o = view.origin.xyz * P.inv_spacing.xyz + P.center.xyz;

    // Slab test against the voxel box [-0.5, n - 0.5]; with skipping, against the box of cells
    // that are not empty (every sample outside it has alpha 0, so this is lossless too).
    float t_enter = 0.0;
    float t_exit = BIG;
    bvec3 moving = notEqual(d, vec3(0.0));
    vec3 inv_d = vec3(0.0);
    for (int a = 0; a < 3; ++a) {
        precise float lo = -0.5;
        precise float hi = float(P.dims[a]) - 0.5;
#if SKIP
        if (occ_lo[a] > occ_hi[a]) {
            t_exit = -1.0;
        }
        if (occ_lo[a] > 0u && occ_lo[a] <= occ_hi[a]) {
            lo = float(occ_lo[a] * CELL);
        }
        if (occ_hi[a] + 1u < P.cells[a]) {
            hi = float((occ_hi[a] + 1u) * CELL);
        }
#endif
        if (moving[a]) {
            inv_d[a] = 1.0 / d[a];
            precise float t0 = (lo - o[a]) * inv_d[a];
            precise float t1 = (hi - o[a]) * inv_d[a];
            t_enter = max(t_enter, min(t0, t1));
            t_exit = min(t_exit, max(t0, t1));
        } else if (o[a] < lo || o[a] > hi) {
            t_exit = -1.0;
        }
    }

    float jitter = 0.0;
    if (P.control.y != 0u) {
        uint h = hash(hash(hash(P.image.w) ^ floatBitsToUint(view.shift.z)) ^ (gid.y * width + gid.x));
        jitter = float(h >> 8u) * (1.0 / 16777216.0);
    }

    vec4 acc;
    uint i;
    if (pc.first_pass != 0u) {
        acc = vec4(0.0);
        i = t_exit > t_enter ? first_sample_at(t_enter, jitter) : DONE;
    } else {
        acc = out_rgba[pix];
        i = next_sample[pix];
    }

    float ert = P.march.z;
    uint budget = P.control.x;
    bool done = i == DONE;
    ivec3 stp = ivec3(sign(d));
#if SKIP
    ivec3 cell = ivec3(0);
    vec3 exits = vec3(BIG);
    bool empty = false;
    if (!done) {
        cell = cell_of(sample_pos(o, d, sample_t(i, jitter)));
        exits = cell_exits(cell, o, inv_d, moving, stp);
        empty = is_empty(cell);
    }
#endif
    for (uint it = 0u; it < budget && !done; ++it) {
        float t = sample_t(i, jitter);
        if (t >= t_exit) {
            done = true;
            break;
        }
#if SKIP
        float t_cell = min(min(exits.x, exits.y), exits.z);
        if (empty || t >= t_cell) {
            // Leave the cell: skip its remaining samples (all of alpha 0 when it is empty).
            if (empty) {
                if (t_cell >= t_exit) {
                    done = true;
                    break;
                }
                i = max(i, first_sample_at(t_cell, jitter));
            }
            int axis = exits.x <= exits.y ? (exits.x <= exits.z ? 0 : 2) : (exits.y <= exits.z ? 1 : 2);
            cell[axis] += stp[axis];
            if (cell[axis] < 0 || cell[axis] >= g_cells[axis]) {
                done = true;
                break;
            }
            exits = cell_exits(cell, o, inv_d, moving, stp);
            empty = is_empty(cell);
            continue;
        }
#endif
        vec3 p = sample_pos(o, d, t);
        // Clipped samples contribute nothing; planes a scene does not use are not compiled in.
        if (CLIP_PLANES > 0u && clipped(P.clip[0], p)
                || CLIP_PLANES > 1u && clipped(P.clip[1], p)
                || CLIP_PLANES > 2u && clipped(P.clip[2], p)
                || CLIP_PLANES > 3u && clipped(P.clip[3], p)) {
            i += 1u;
            continue;
        }
        vec4 s = classify(sample_volume(p));
        if (SHADING && s.a > 0.0) {
            s.rgb = shade(s.rgb, p, to_eye, half_vec);
        }
        precise float w = (1.0 - acc.a) * s.a;
        precise vec3 rgb = acc.rgb + w * s.rgb;
        precise float alpha = acc.a + w;
        acc = vec4(rgb, alpha);
        i += 1u;
        if (acc.a >= ert) {
            done = true;
        }
    }
    out_rgba[pix] = acc;
    next_sample[pix] = done ? DONE : i;
}
