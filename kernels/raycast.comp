#version 460
// variants: skip=SKIP:1
// variants: noskip=SKIP:0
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
//
// Effects are specialization constants, so a scene pays only for those it uses: clipping planes
// (12), Blinn-Phong shading (13), an isosurface (14) and global illumination (15).
//
// Layered rendering (16): a ray's samples are split by depth into P.layers.z slabs bounded by
// planes parallel to the image plane, spaced evenly in inverse depth, and each slab is
// composited front to back on its own into its own output image (layer k of view v at
// out_rgba[(v * layers + k) * height * width + pixel]; the host zero-fills them). A sample at
// ray parameter t has depth t / len (len: the length of the unnormalised direction, whose
// forward component is 1), so its slab is floor((1/z_near - len / t) * layers_per_inverse_mm).
// The slab index only grows along a ray. Early termination is per layer by default: a slab whose
// alpha reaches the threshold stops, and the march jumps to the first sample of the next slab,
// which another view may see past the front that hides it here. With LAYER_RAY_TERMINATION the
// ray stops as the plain one does, once the layers composited so far reach the threshold; the
// slabs behind stay empty.
//
// Pixel lists (17): instead of whole views, the dispatch casts the rays of a list of pixels
// (probes, re-rendered tiles), each entry (view slot, y << 16 | x); ray r of the list is written
// to out_rgba[r]. A listed pixel runs the same arithmetic as in a whole view, so it is
// bit-identical to that view's pixel.
//
// Isosurface: sample i crosses the surface when it and sample i-1 (both evaluated, unclipped)
// lie on different sides of the isovalue (s >= iso); the crossing is bisected 10 times
// (ISO_BISECTIONS in march.rs), shaded, and composited before sample i. With skipping, the
// classification keeps every cell whose neighbourhood's value range straddles the isovalue, so
// every bracketing pair lies in kept cells and skipping stays lossless.

#include "volume.glsl"

#include "spec_ids.glsl"
layout(local_size_x_id = SPEC_LOCAL_X, local_size_y_id = SPEC_LOCAL_Y, local_size_z = 1) in;

const uint CELL = 8u;
layout(constant_id = SPEC_RAYCAST_CLIP_PLANES) const uint CLIP_PLANES = 0u; // 0..4
layout(constant_id = SPEC_RAYCAST_SHADING) const bool SHADING = false;   // Blinn-Phong from central differences
layout(constant_id = SPEC_RAYCAST_ISO) const bool ISO = false;       // isosurface by bisection
layout(constant_id = SPEC_RAYCAST_GI) const bool GI = false;        // shadows and ambient occlusion
layout(constant_id = SPEC_RAYCAST_LAYERED) const bool LAYERED = false;   // one output image per depth slab
layout(constant_id = SPEC_RAYCAST_PIXEL_LIST) const bool PIXEL_LIST = false; // rays of listed pixels, not whole views
// Layered: the ray stops as a plain one (true) or each slab on its own. A constant, not a
// parameter: on lavapipe the loop runs the per-slab termination's store and jump on every
// sample, masked, whether a lane takes it or not (a fifth of a layered render's time).
layout(constant_id = SPEC_RAYCAST_LAYER_RAY_TERMINATION) const bool LAYER_RAY_TERMINATION = false;
// Layered, a dispatch holds only the layers first_layer..layer_end of one view (its layers take
// more than one binding): the march stops at a slab past them. A constant, so that the march
// loop of every other render carries no test for it.
layout(constant_id = SPEC_RAYCAST_LAYER_RANGES) const bool LAYER_RANGES = false;
// Seeded (plain views): a ray's first pass resumes a front composite that another kernel left
// in the output, at the first sample of the slab its state names (P.layers' slabs; DONE: the
// ray is not cast), as the reprojection's refinement needs.
layout(constant_id = SPEC_RAYCAST_SEEDED) const bool SEEDED = false;
const uint NO_PREV = 0xffffffffu;
const uint DONE = 0xffffffffu;
const float BIG = 3.0e38;

struct ViewParams {
    vec4 origin;   // camera position, world (mm, volume centre at 0)
    vec4 shift;    // xy: image-plane shift (convergence plane), z: grid index
};

layout(std430, set = 0, binding = 8) readonly buffer Empty { uint cell_empty[]; };
// Per entry: f16 (r, g, b, a) of the entry and of the next one, so a lookup is one 16-byte load.
layout(set = 0, binding = 9) uniform usamplerBuffer tf;
layout(std140, set = 0, binding = 10) uniform Params {
    uvec4 dims;        // xyz voxels, w = slices per chunk
    uvec4 cells;       // xyz macro cells, w = transfer-function table length
    uvec4 image;       // width, height, views of the batch (pixel lists: entries), jitter seed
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
    vec4 iso;          // x: isovalue (u16 units), y: opacity, z: 1 when on
    vec4 iso_color;    // straight RGB
    uvec4 illum;       // xyz: illumination grid dims, w: voxels per grid step
    vec4 illum_scale;  // x: 1 / voxels per grid step
    vec4 layers;       // x: 1 / depth of the near plane (1/mm), y: slabs per 1/mm, z: slabs, w: 1/mm per slab
    uvec4 layer_control; // x: 1 to terminate the ray rather than the slab (the twin's; the kernel's is a constant)
    ViewParams views[128]; // MAX_RIG_VIEWS
} P;
layout(std430, set = 0, binding = 11) buffer Out { vec4 out_rgba[]; };
// Per ray: the next sample index (DONE when finished) and, for the isosurface, the value of the
// previous sample (NO_PREV when there is none to bracket a crossing with).
layout(std430, set = 0, binding = 12) buffer State { uvec2 state[]; };
// The box of cells that are not empty, from the classification (macrocell.comp).
layout(std430, set = 0, binding = 13) readonly buffer Occupied { uint occ_lo[3]; uint occ_hi[3]; };
// Illumination volume (illumination.comp): per grid point, unorm16 transmittance towards the
// light (low half) and ambient occlusion (high half).
layout(std430, set = 0, binding = 14) readonly buffer Illum { uint illum[]; };
// Layered rendering: per ray, the slab being composited and the alpha of the slabs in front of
// it (kept between dispatches).
layout(std430, set = 0, binding = 15) buffer LayerState { uvec2 layer_state[]; };
// Pixel lists: per ray, (view slot, y << 16 | x); P.image.z is the number of entries.
layout(std430, set = 0, binding = 16) readonly buffer PixelList { uvec2 pixel_list[]; };

#include "sampling.glsl"

// first_pass: 1 on a ray's first dispatch. first_slot: this dispatch's views are slots
// first_slot.. (the output binding holds their pixels alone: a device binds at most so many bytes
// at a time; state and pixel lists are indexed over all the views). Layered, where one view's
// layers are more than one binding holds, a dispatch takes one view and its layers
// first_layer..layer_end alone: a ray stops, to resume in the next range's dispatch, at the first
// sample of a slab past the range (otherwise first_layer is 0 and layer_end the layer count).
// origin: whole views, the first pixel (x | y << 16) of the rectangle the dispatch covers (the
// rays that can meet the occupied box; the host fills the rest of the output with zeros).
// slot_end: the slot past this dispatch's views. view_group: whole views, the number of views
// whose tile is cast before the next tile (workgroup x = tile x * view_group + view in group,
// z = group of views): a CPU driver runs workgroups in order, and neighbouring views of one
// tile march through the same voxels while they are in its caches.
layout(push_constant) uniform Push { uint first_pass; uint first_slot; uint first_layer; uint layer_end; uint origin; uint slot_end; uint view_group; } pc;

// Parameters the march loop uses, copied out of the storage buffer once per invocation: on
// lavapipe a storage load in the loop is a loop over the lanes on every iteration (the clipping
// planes read in the loop took a tenth of a clipped scene's time).
uvec3 g_dims;
uint g_chunk_slices;
ivec3 g_cells;
uint g_tf_last;
float g_dt;
float g_inv_dt;
float g_scale;
vec4 g_clip0, g_clip1, g_clip2, g_clip3; // separate, not an array: no dynamic indexing
vec3 g_inv_spacing;
vec3 g_light;
vec4 g_phong;
uvec3 g_illum_dims;
float g_illum_scale;
vec4 g_layers;

#define INV_U16_MAX uintBitsToFloat(0x37800080u)

uint hash(uint x) {
    x ^= x >> 16u; x *= 0x7feb352du;
    x ^= x >> 15u; x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

float sample_volume(vec3 p) {
    return trilinear(p, g_dims, g_chunk_slices);
}

vec4 classify(float s) {
    return lookup(s, g_scale, g_tf_last);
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

// The depth slab of the sample at ray parameter t (see the header).
uint layer_of(float t, float len) {
    precise float x = (g_layers.x - len / t) * g_layers.y;
    float last = g_layers.z - 1.0;
    return x < 1.0 ? 0u : (x >= last ? uint(last) : uint(x));
}

// The ray parameter of the front face of slab k.
float layer_start(uint k, float len) {
    precise float wk = g_layers.x - float(k) * g_layers.w;
    precise float t = len / wk;
    return t;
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

#if SKIP
// The walk's cell at sample position p, as a ray starts or resumes there.
void walk_from(vec3 p, vec3 o, vec3 inv_d, bvec3 moving, ivec3 stp, out ivec3 cell, out vec3 exits, out bool empty) {
    cell = cell_of(p);
    exits = cell_exits(cell, o, inv_d, moving, stp);
    empty = is_empty(cell);
}
#endif

// (transmittance towards the light, ambient occlusion) at voxel position p, trilinear in the
// illumination grid.
vec2 sample_illum(vec3 p) {
    uvec3 n = g_illum_dims;
    precise vec3 q = clamp(p * g_illum_scale, vec3(0.0), vec3(n - 1u));
    precise vec3 q0 = floor(q);
    precise vec3 f = q - q0;
    uvec3 i0 = uvec3(q0);
    uvec3 i1 = min(i0 + 1u, n - 1u);
    uint w000 = illum[(i0.z * n.y + i0.y) * n.x + i0.x];
    uint w100 = illum[(i0.z * n.y + i0.y) * n.x + i1.x];
    uint w010 = illum[(i0.z * n.y + i1.y) * n.x + i0.x];
    uint w110 = illum[(i0.z * n.y + i1.y) * n.x + i1.x];
    uint w001 = illum[(i1.z * n.y + i0.y) * n.x + i0.x];
    uint w101 = illum[(i1.z * n.y + i0.y) * n.x + i1.x];
    uint w011 = illum[(i1.z * n.y + i1.y) * n.x + i0.x];
    uint w111 = illum[(i1.z * n.y + i1.y) * n.x + i1.x];
    vec2 v000 = vec2(w000 & 0xffffu, w000 >> 16u), v100 = vec2(w100 & 0xffffu, w100 >> 16u);
    vec2 v010 = vec2(w010 & 0xffffu, w010 >> 16u), v110 = vec2(w110 & 0xffffu, w110 >> 16u);
    vec2 v001 = vec2(w001 & 0xffffu, w001 >> 16u), v101 = vec2(w101 & 0xffffu, w101 >> 16u);
    vec2 v011 = vec2(w011 & 0xffffu, w011 >> 16u), v111 = vec2(w111 & 0xffffu, w111 >> 16u);
    precise vec2 c00 = v000 + f.x * (v100 - v000);
    precise vec2 c10 = v010 + f.x * (v110 - v010);
    precise vec2 c01 = v001 + f.x * (v101 - v001);
    precise vec2 c11 = v011 + f.x * (v111 - v011);
    precise vec2 c0 = c00 + f.y * (c10 - c00);
    precise vec2 c1 = c01 + f.y * (c11 - c01);
    precise vec2 c = (c0 + f.z * (c1 - c0)) * INV_U16_MAX;
    return c;
}

// The volume's gradient at p by central differences, in world units.
vec3 gradient(vec3 p) {
    precise float gx = sample_volume(p + vec3(1.0, 0.0, 0.0)) - sample_volume(p - vec3(1.0, 0.0, 0.0));
    precise float gy = sample_volume(p + vec3(0.0, 1.0, 0.0)) - sample_volume(p - vec3(0.0, 1.0, 0.0));
    precise float gz = sample_volume(p + vec3(0.0, 0.0, 1.0)) - sample_volume(p - vec3(0.0, 0.0, 1.0));
    precise vec3 g = vec3(gx, gy, gz) * g_inv_spacing;
    return g;
}

// Lighting of a sample's colour: Blinn-Phong with the normal along the gradient g (from
// `gradient`) when `use_normal`, times the shadow and ambient occlusion of global illumination
// when GI. A zero gradient (flat region) has no normal: the colour stays unshaded, or under GI
// takes only ambient occlusion and shadow.
vec3 light_sample(vec3 rgb, vec3 p, bool use_normal, vec3 grad, vec3 to_eye, vec3 half_vec) {
    float shadow = 1.0;
    float ao = 1.0;
    if (GI) {
        vec2 il = sample_illum(p);
        shadow = il.x;
        ao = il.y;
    }
    precise vec3 g = vec3(0.0);
    precise float g2 = 0.0;
    if (use_normal) {
        g = grad;
        g2 = g.x * g.x + g.y * g.y + g.z * g.z;
    }
    if (g2 == 0.0) {
        if (!GI) {
            return rgb;
        }
        precise vec3 c = rgb * (g_phong.x * ao + g_phong.y * shadow);
        return min(c, vec3(1.0));
    }
    precise vec3 n = g / sqrt(g2);
    precise float facing = n.x * to_eye.x + n.y * to_eye.y + n.z * to_eye.z;
    if (facing < 0.0) {
        n = -n;
    }
    precise float nl = max(n.x * g_light.x + n.y * g_light.y + n.z * g_light.z, 0.0);
    precise float nh = max(n.x * half_vec.x + n.y * half_vec.y + n.z * half_vec.z, 0.0);
    float spec = nh > 0.0 ? pow(nh, g_phong.w) : 0.0;
    precise vec3 c = rgb * (g_phong.x * ao + g_phong.y * nl * shadow) + g_phong.z * spec * shadow;
    return min(c, vec3(1.0));
}

// One bisection step of the bracket [lo, hi] of an isosurface crossing (lo on the side of the
// previous sample). Called 10 times without a loop: lavapipe counts the iterations
// of nested loops against one limit.
void bisect(inout float lo, inout float hi, bool prev_above, vec3 o, vec3 d, float iso) {
    precise float tm = (lo + hi) * 0.5;
    bool above = sample_volume(sample_pos(o, d, tm)) >= iso;
    if (above == prev_above) {
        lo = tm;
    } else {
        hi = tm;
    }
}

// Where the walk meets the box's exit or the grid's edge at t_cell (see the walk in main): the
// run being extended (phase 1 or 3) ends there; a gap (phase 2) leaves no next run, as
// t_next_start, still negative, says.
void end_walk(uint phase, float t_cell, inout float t_run_end, inout float t_next_end) {
    if (phase == 1u) {
        t_run_end = t_cell;
    } else if (phase == 3u) {
        t_next_end = t_cell;
    }
}

void main() {
    uint width = P.image.x;
    uint height = P.image.y;
    // This ray's pixel (px, py) of view slot `slot`, and its index `pix` in the output.
    uint px, py, slot, pix;
    if (PIXEL_LIST) {
        pix = gl_WorkGroupID.x * (gl_WorkGroupSize.x * gl_WorkGroupSize.y) + gl_LocalInvocationIndex;
        if (pix >= P.image.z) return;
        uvec2 e = pixel_list[pix];
        slot = e.x;
        px = e.y & 0xffffu;
        py = e.y >> 16u;
    } else {
        uvec2 tile = uvec2(gl_WorkGroupID.x / pc.view_group, gl_WorkGroupID.y);
        uvec2 local = tile * gl_WorkGroupSize.xy + gl_LocalInvocationID.xy;
        px = local.x + (pc.origin & 0xffffu);
        py = local.y + (pc.origin >> 16u);
        slot = pc.first_slot + gl_WorkGroupID.z * pc.view_group + gl_WorkGroupID.x % pc.view_group;
        if (px >= width || py >= height || slot >= pc.slot_end) return;
        pix = (slot * height + py) * width + px;
    }
    // A resumed ray's state, or a seeded render's seed; read once (a storage load is a loop over
    // the lanes). A finished ray, or an unseeded pixel (its seed is DONE), keeps its output.
    uvec2 st_in = uvec2(DONE, NO_PREV);
    if (pc.first_pass == 0u || SEEDED) {
        st_in = state[pix];
        if (st_in.x == DONE) return;
    }
    g_dims = P.dims.xyz;
    g_chunk_slices = P.dims.w;
    g_cells = ivec3(P.cells.xyz);
    g_tf_last = P.cells.w - 2u;
    g_dt = P.march.x;
    g_inv_dt = P.march.y;
    g_scale = P.march.w;
    g_clip0 = CLIP_PLANES > 0u ? P.clip[0] : vec4(0.0);
    g_clip1 = CLIP_PLANES > 1u ? P.clip[1] : vec4(0.0);
    g_clip2 = CLIP_PLANES > 2u ? P.clip[2] : vec4(0.0);
    g_clip3 = CLIP_PLANES > 3u ? P.clip[3] : vec4(0.0);
    g_inv_spacing = P.inv_spacing.xyz;
    g_light = P.light.xyz;
    g_phong = P.phong;
    g_illum_dims = P.illum.xyz;
    g_illum_scale = P.illum_scale.x;
    g_layers = P.layers;

    ViewParams view = P.views[slot];
    precise float u = ((float(px) + 0.5) * P.lens.z - 1.0) * P.lens.x + view.shift.x;
    precise float v = (1.0 - (float(py) + 0.5) * P.lens.w) * P.lens.y + view.shift.y;
    precise vec3 dw = P.forward.xyz + u * P.right.xyz + v * P.up.xyz;
    precise float len2 = dw.x * dw.x + dw.y * dw.y + dw.z * dw.z;
    precise float len = sqrt(len2);
    precise vec3 dn = dw / len;
    // Shading: the direction to the eye and the Blinn-Phong half vector, per ray.
    vec3 to_eye = vec3(0.0);
    vec3 half_vec = vec3(0.0);
    if (SHADING || ISO || GI) {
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
        uint h = hash(hash(hash(P.image.w) ^ floatBitsToUint(view.shift.z)) ^ (py * width + px));
        jitter = float(h >> 8u) * (1.0 / 16777216.0);
    }

    // Layer k of this ray is stored at out_rgba[base + k * view_px]; without layers, k = 0.
    uint n_layers = LAYERED ? uint(P.layers.z) : 1u;
    uint view_px = width * height;
    // Relative to the binding, which starts at layer first_layer (wrapping before it is undone
    // by the index of a layer in the range).
    uint base = PIXEL_LIST ? pix : (slot - pc.first_slot) * n_layers * view_px + py * width + px - pc.first_layer * view_px;
    uint cur_k = 0u;
    float a_front = 0.0;
    const bool ray_termination = LAYERED && LAYER_RAY_TERMINATION;
    vec4 acc;
    uint i;
    uint prev_bits = NO_PREV;
    if (pc.first_pass != 0u && SEEDED) {
        acc = out_rgba[base];
        // A front already opaque is where the plain ray stopped.
        i = t_exit > t_enter && acc.a < P.march.z
            ? max(first_sample_at(t_enter, jitter), first_sample_at(layer_start(st_in.x, len), jitter))
            : DONE;
    } else if (pc.first_pass != 0u) {
        acc = vec4(0.0);
        i = t_exit > t_enter ? first_sample_at(t_enter, jitter) : DONE;
    } else {
        if (LAYERED) {
            uvec2 ls = layer_state[pix];
            cur_k = ls.x;
            a_front = uintBitsToFloat(ls.y);
            // Stopped past this dispatch's layers: the next range's dispatches resume it.
            if (cur_k >= pc.layer_end) return;
        }
        acc = out_rgba[base + cur_k * view_px];
        i = st_in.x;
        prev_bits = st_in.y;
    }
    float iso = P.iso.x;

    float ert = P.march.z;
    uint budget = P.control.x;
    bool done = i == DONE;
    // The first sample at or past the exit.
    uint i_exit = done ? 0u : first_sample_at(t_exit, jitter);
    ivec3 stp = ivec3(sign(d));
#if SKIP
    ivec3 cell = ivec3(0);
    vec3 exits = vec3(BIG);
    bool empty = false;
    if (!done) {
        walk_from(sample_pos(o, d, sample_t(i, jitter)), o, inv_d, moving, stp, cell, exits, empty);
    }
#endif
    // An isosurface crossing leaves the march loop, is bisected, shaded and composited below,
    // and the march resumes at the same sample: keeping that code out of the hot loop keeps
    // the loop small (on lavapipe, inlining it there made every sample several times slower).
    // With skipping, the cell walk is a loop of its own beside the march loop: lavapipe runs
    // both sides of a branch on every iteration, masked, so in one loop every sample paid for
    // a cell step too; separate loops each run only while some lane needs them.
    uint it = 0u;
    // The end of the run of cells that are not empty that sample i lies in (none yet).
    float t_run_end = -1.0;
    // The next run after the gap behind it (t_next_start < 0: none known). The march loop
    // takes it up before it returns to the walk, so a walk from phase 0 starts with none.
    float t_next_start = -1.0;
    float t_next_end = -1.0;
    // The first round runs on its own, outside the loop that repeats rounds: on lavapipe a
    // march loop nested in another loop costs about a quarter more per sample, and most rays
    // finish in their first round. Only where a round can end in an isosurface crossing or a
    // slab's termination (handled after the round, in the loop) do all rounds run in the loop.
    if (!ISO && !LAYERED) {
#include "raycast_round.glsl"
    }
    // Only rays with samples and budget left enter the loop (a round fetches its first sample,
    // and its gradient when shading, before it marches): most are done after the first round.
    while (!done && it < budget) {
#include "raycast_round.glsl"
    if (leave_run) {
        continue;
    }
    if (ISO && crossing) {
        // The crossing between samples i - 1 and i, composited before sample i.
        float lo = cross_lo;
        float hi = sample_t(i, jitter);
        bool prev_above = !(cross_value >= iso);
        bisect(lo, hi, prev_above, o, d, iso); bisect(lo, hi, prev_above, o, d, iso);
        bisect(lo, hi, prev_above, o, d, iso); bisect(lo, hi, prev_above, o, d, iso);
        bisect(lo, hi, prev_above, o, d, iso); bisect(lo, hi, prev_above, o, d, iso);
        bisect(lo, hi, prev_above, o, d, iso); bisect(lo, hi, prev_above, o, d, iso);
        bisect(lo, hi, prev_above, o, d, iso); bisect(lo, hi, prev_above, o, d, iso);
        precise float t_hit = (lo + hi) * 0.5;
        vec3 p_hit = sample_pos(o, d, t_hit);
        vec3 rgb = light_sample(P.iso_color.rgb, p_hit, true, gradient(p_hit), to_eye, half_vec);
        precise float w = (1.0 - acc.a) * P.iso.y;
        precise vec3 c = acc.rgb + w * rgb;
        precise float alpha = acc.a + w;
        acc = vec4(c, alpha);
        if (ray_termination) {
            precise float total = a_front + (1.0 - a_front) * acc.a;
            if (total >= ert) {
                done = true;
                break;
            }
        } else if (acc.a >= ert) {
            if (!LAYERED || cur_k + 1u >= n_layers) {
                done = true;
                break;
            }
            out_rgba[base + cur_k * view_px] = acc;
            acc = vec4(0.0);
            cur_k += 1u;
            i = max(i, first_sample_at(layer_start(cur_k, len), jitter));
            prev_bits = NO_PREV;
            if (LAYER_RANGES && cur_k >= pc.layer_end) {
                break;
            }
            restart = true;
        }
        if (!restart) {
            // Sample i is marched again; with itself as the previous value it brackets no
            // crossing.
            prev_bits = floatBitsToUint(cross_value);
            continue;
        }
    }
    if (!restart) {
        break;
    }
    // A slab's termination jumped within the run or past it: the walk starts again where the
    // ray lands (a walk that had gone on past the next run would take the next run's samples
    // for an empty cell's).
#if SKIP
    walk_from(sample_pos(o, d, sample_t(i, jitter)), o, inv_d, moving, stp, cell, exits, empty);
    t_run_end = -1.0;
    t_next_start = -1.0;
#endif
    }
    // A ray that stopped at a slab past its range holds nothing of it yet (its layer is zero).
    if (!LAYERED || cur_k < pc.layer_end) {
        out_rgba[base + cur_k * view_px] = acc;
    }
    state[pix] = uvec2(done ? DONE : i, prev_bits);
    if (LAYERED) {
        layer_state[pix] = uvec2(cur_k, floatBitsToUint(a_front));
    }
}
