#version 460
// variants: upsample=OP:1
// variants: upsample_back=OP:2
// variants: residual_add=OP:3
// variants: relu_back=OP:4
// variants: tile_sum=OP:5
// variants: add=OP:6
// variants: l1_loss=OP:7
//
// The element-wise steps of training (src/train): the forward steps the inference kernel fuses
// but training needs on their own (the upsampled input a weight gradient reads; the ReLU
// output before a residual is added, which the ReLU's backward needs), the loss, and the
// backward of upsampling, pooling, ReLU and the tiled adds. All f32. Every sum is written out
// in the order the Rust reference (src/train/reference.rs) follows, so both agree bit for bit.
//
//   upsample       dst[c][2h][2w] = align_corners bilinear x2 of src[c][h][w] (as conv3x3.comp)
//   upsample_back  g_src[c][y][x] += sum over the upsampled positions (py asc., px asc.) that
//                  read (y, x) of (g[py][px] * wy) * wx, zero weights left out
//   residual_add   out[o][p] = r[o][p] + res[o mod rc][p]
//   relu_back      dv = g_out (+ 0.25 * g_pool of the pixel's 2x2 cell); da = r > 0 ? dv : 0
//   tile_sum       g_res[c][p] += ((dv[c] + dv[c + rc]) + dv[c + 2 rc]) ...
//   add            dst[i] += src[i]
//   l1_loss        pred = out * std + mean; g = sign(pred - target) * scale * std; per
//                  workgroup the sum of |pred - target| (lanes in order)

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    uvec4 u0;
    uvec4 u1;
    vec4 f0;
    vec4 mean;
    vec4 std_;
} pc;

// Element index of a 1-D job spread over a 2-D grid of workgroups (the x count is limited).
uint element() {
    return (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
}

// align_corners source position of output position p: lower sample lo, upper hi (clamped),
// fraction f.
void source(uint p, uint n_in, float step, out uint lo, out uint hi, out float f) {
    precise float s = float(p) * step;
    lo = uint(s);
    hi = min(lo + 1u, n_in - 1u);
    precise float fr = s - float(lo);
    f = fr;
}

#if OP == 1
layout(std430, set = 0, binding = 0) readonly buffer Src { float src[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dst { float dst[]; };
// u0 = (channels, h, w), f0 = (step y, step x)
void main() {
    uint c = pc.u0.x, h = pc.u0.y, w = pc.u0.z;
    uint oh = 2u * h, ow = 2u * w;
    uint i = element();
    if (i >= c * oh * ow) return;
    uint ch = i / (oh * ow);
    uint y = (i / ow) % oh;
    uint x = i % ow;
    uint y0, y1, x0, x1;
    float fy, fx;
    source(y, h, pc.f0.x, y0, y1, fy);
    source(x, w, pc.f0.y, x0, x1, fx);
    uint plane = ch * h * w;
    float a = src[plane + y0 * w + x0], b = src[plane + y0 * w + x1];
    float cc = src[plane + y1 * w + x0], d = src[plane + y1 * w + x1];
    precise float top = a + fx * (b - a);
    precise float bottom = cc + fx * (d - cc);
    precise float v = top + fy * (bottom - top);
    dst[i] = v;
}
#elif OP == 2
layout(std430, set = 0, binding = 0) readonly buffer G { float g[]; };
layout(std430, set = 0, binding = 1) buffer GSrc { float g_src[]; };

// The weight with which output position p reads source sample q (0 where it does not).
float weight(uint p, uint q, uint n_in, float step) {
    uint lo, hi;
    float f;
    source(p, n_in, step, lo, hi, f);
    if (lo == hi) return q == lo ? 1.0 : 0.0;
    precise float one_minus = 1.0 - f;
    return q == lo ? one_minus : (q == hi ? f : 0.0);
}

// u0 = (channels, h, w) of the source, f0 = (step y, step x)
void main() {
    uint c = pc.u0.x, h = pc.u0.y, w = pc.u0.z;
    uint oh = 2u * h, ow = 2u * w;
    uint i = element();
    if (i >= c * h * w) return;
    uint ch = i / (h * w);
    uint qy = (i / w) % h;
    uint qx = i % w;
    precise float acc = 0.0;
    // Positions 2q-2 .. 2q+3 hold every output position that can read sample q.
    for (int py = int(2u * qy) - 2; py <= int(2u * qy) + 3; ++py) {
        if (py < 0 || py >= int(oh)) continue;
        float wy = weight(uint(py), qy, h, pc.f0.x);
        if (wy == 0.0) continue;
        for (int px = int(2u * qx) - 2; px <= int(2u * qx) + 3; ++px) {
            if (px < 0 || px >= int(ow)) continue;
            float wx = weight(uint(px), qx, w, pc.f0.y);
            if (wx == 0.0) continue;
            precise float t = (g[(ch * oh + uint(py)) * ow + uint(px)] * wy) * wx;
            acc = acc + t;
        }
    }
    precise float s = g_src[i] + acc;
    g_src[i] = s;
}
#elif OP == 3
layout(std430, set = 0, binding = 0) readonly buffer R { float r[]; };
layout(std430, set = 0, binding = 1) readonly buffer Res { float res[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Out { float out_[]; };
// u0 = (channels, pixels, residual channels)
void main() {
    uint n = pc.u0.x * pc.u0.y;
    uint i = element();
    if (i >= n) return;
    uint o = i / pc.u0.y;
    uint p = i % pc.u0.y;
    precise float v = r[i] + res[(o % pc.u0.z) * pc.u0.y + p];
    out_[i] = v;
}
#elif OP == 4
layout(std430, set = 0, binding = 0) readonly buffer GOut { float g_out[]; };
layout(std430, set = 0, binding = 1) readonly buffer GPool { float g_pool[]; };
layout(std430, set = 0, binding = 2) readonly buffer R { float r[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Dv { float dv[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Da { float da[]; };
// u0 = (channels, h, w, flags: 1 the output has a gradient, 2 the pooled output has one,
// 4 write dv)
void main() {
    uint c = pc.u0.x, h = pc.u0.y, w = pc.u0.z, flags = pc.u0.w;
    uint i = element();
    if (i >= c * h * w) return;
    uint ch = i / (h * w);
    uint y = (i / w) % h;
    uint x = i % w;
    precise float v = 0.0;
    bool has_out = (flags & 1u) != 0u;
    bool has_pool = (flags & 2u) != 0u;
    float pooled = 0.0;
    if (has_pool) {
        uint hh = h / 2u, hw = w / 2u;
        precise float q = g_pool[(ch * hh + y / 2u) * hw + x / 2u] * 0.25;
        pooled = q;
    }
    if (has_out && has_pool) {
        v = g_out[i] + pooled;
    } else if (has_out) {
        v = g_out[i];
    } else {
        v = pooled;
    }
    if ((flags & 4u) != 0u) dv[i] = v;
    da[i] = r[i] > 0.0 ? v : 0.0;
}
#elif OP == 5
layout(std430, set = 0, binding = 0) readonly buffer Dv { float dv[]; };
layout(std430, set = 0, binding = 1) buffer GRes { float g_res[]; };
// u0 = (residual channels, pixels, tiles)
void main() {
    uint rc = pc.u0.x, px = pc.u0.y, tiles = pc.u0.z;
    uint i = element();
    if (i >= rc * px) return;
    precise float s = dv[i];
    for (uint t = 1u; t < tiles; ++t) {
        s = s + dv[t * rc * px + i];
    }
    precise float v = g_res[i] + s;
    g_res[i] = v;
}
#elif OP == 6
layout(std430, set = 0, binding = 0) readonly buffer Src { float src[]; };
layout(std430, set = 0, binding = 1) buffer Dst { float dst[]; };
// u0 = (n)
void main() {
    uint i = element();
    if (i >= pc.u0.x) return;
    precise float v = dst[i] + src[i];
    dst[i] = v;
}
#elif OP == 7
layout(std430, set = 0, binding = 0) readonly buffer Out { float out_[]; };
layout(std430, set = 0, binding = 1) readonly buffer Target { float target[]; };
layout(std430, set = 0, binding = 2) writeonly buffer GOut { float g_out[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Partial { float partial[]; };
shared float abs_diff[64];
// u0 = (n, pixels, first partial), f0.x = scale (1 / values in the minibatch)
void main() {
    uint i = element();
    uint lane = gl_LocalInvocationID.x;
    float e = 0.0;
    if (i < pc.u0.x) {
        uint c = (i / pc.u0.y) % 4u;
        precise float pred = out_[i] * pc.std_[c] + pc.mean[c];
        precise float d = pred - target[i];
        precise float step = pc.f0.x * pc.std_[c];
        g_out[i] = d > 0.0 ? step : (d < 0.0 ? -step : 0.0);
        e = abs(d);
    }
    abs_diff[lane] = e;
    barrier();
    if (lane == 0u) {
        precise float s = abs_diff[0];
        for (uint l = 1u; l < 64u; ++l) s = s + abs_diff[l];
        partial[pc.u0.z + gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x] = s;
    }
}
#endif
