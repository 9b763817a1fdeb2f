#version 460
// variants: f32=PREC:0 f32_up=PREC:0,UPSAMPLE:1 f16=PREC:1 f16_up=PREC:1,UPSAMPLE:1 f16a=PREC:2 f16a_up=PREC:2,UPSAMPLE:1
//
// Fused 3x3 convolution (stride 1, zero padding 1) + bias + ReLU of the LFSN networks, with
// what SPEC §4 puts around it fused in:
//   UPSAMPLE=1  the input is the align_corners bilinear x2 upsampling of a half-size tensor,
//               sampled while loading (the decoders' third conv);
//   POOL        the output is also written 2x2-average-pooled (the encoders' second conv);
//   RESIDUAL    a tensor is added after the ReLU, channel o taking channel o mod res_c (skips,
//               tiled repeats, the volume branch's final add);
//   WRITE_OUT   the full-size output is written (off where only the pooled one is read).
// Precision: PREC=0 f32 storage and arithmetic; PREC=1 f16 storage, f32 arithmetic; PREC=2 f16
// storage and f16 arithmetic. Stored values saturate at +-65504 before the f16 conversion.
//
// Each invocation computes a 2x2 block of output pixels for OCB output channels; a workgroup
// shares one block of output channels (gl_WorkGroupID.z), so every weight address is uniform
// across it and the driver loads each weight once for all lanes. Per input channel the
// invocation loads its 4x4 input window once and reuses it for 9 taps x 4 pixels x OCB channels.
//
// Accumulation order (the Rust reference, src/net/reference.rs, follows it): per output value,
// acc = bias; for ci, for ky, for kx: acc = acc + w * x, every product and sum rounded (precise:
// no FMA contraction), padding taking part as x = 0.

#ifndef UPSAMPLE
#define UPSAMPLE 0
#endif

#if PREC != 0
#extension GL_EXT_shader_16bit_storage : require
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#define ST float16_t
#define STORE(v) float16_t(clamp((v), -65504.0, 65504.0))
#else
#define ST float
#define STORE(v) (v)
#endif

#if PREC == 2
#define AT float16_t
#else
#define AT float
#endif

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;
layout(constant_id = 2) const uint OCB = 8u;
layout(constant_id = 3) const bool POOL = false;
layout(constant_id = 4) const bool RESIDUAL = false;
layout(constant_id = 5) const bool WRITE_OUT = true;

layout(std430, set = 0, binding = 0) readonly buffer In { ST x_in[]; };
// Weights by [output-channel block][input channel][tap ky*3+kx][channel in block].
layout(std430, set = 0, binding = 1) readonly buffer Weights { ST wt[]; };
layout(std430, set = 0, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Out { ST y_out[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Pooled { ST y_pool[]; };
layout(std430, set = 0, binding = 5) readonly buffer Residual { ST res[]; };

layout(push_constant) uniform Push {
    uint cin;
    uint cout;
    uint height;   // output size
    uint width;
    uint in_h;     // input tensor size (half the output's when upsampling)
    uint in_w;
    uint res_c;    // residual channels
    uint pad_;
    float up_sy;   // align_corners source step: (in - 1) / (out - 1)
    float up_sx;
} pc;

float load_in(uint i) {
    return float(x_in[i]);
}

// The input value at output-size position (y, x) of channel ci; 0 outside (zero padding).
AT tap(uint ci, int y, int x) {
    if (y < 0 || x < 0 || y >= int(pc.height) || x >= int(pc.width)) {
        return AT(0.0);
    }
#if UPSAMPLE
    precise float sy = float(y) * pc.up_sy;
    precise float sx = float(x) * pc.up_sx;
    uint y0 = uint(sy);
    uint x0 = uint(sx);
    uint y1 = min(y0 + 1u, pc.in_h - 1u);
    uint x1 = min(x0 + 1u, pc.in_w - 1u);
    precise float fy = sy - float(y0);
    precise float fx = sx - float(x0);
    uint plane = ci * pc.in_h;
    float a = load_in((plane + y0) * pc.in_w + x0);
    float b = load_in((plane + y0) * pc.in_w + x1);
    float c = load_in((plane + y1) * pc.in_w + x0);
    float d = load_in((plane + y1) * pc.in_w + x1);
    precise float top = a + fx * (b - a);
    precise float bottom = c + fx * (d - c);
    precise float v = top + fy * (bottom - top);
    return AT(v);
#else
    return AT(x_in[(ci * pc.height + uint(y)) * pc.width + uint(x)]);
#endif
}

void main() {
    uint bx = gl_GlobalInvocationID.x;
    uint by = gl_GlobalInvocationID.y;
    uint ob = gl_WorkGroupID.z;
    int x0 = int(2u * bx);
    int y0 = int(2u * by);
    if (x0 >= int(pc.width) || y0 >= int(pc.height)) return;

    precise AT acc[4u * OCB];
    for (uint j = 0u; j < OCB; ++j) {
        AT b = AT(bias[ob * OCB + j]);
        acc[j] = b;
        acc[OCB + j] = b;
        acc[2u * OCB + j] = b;
        acc[3u * OCB + j] = b;
    }
    for (uint ci = 0u; ci < pc.cin; ++ci) {
        AT win[16];
        for (int r = 0; r < 4; ++r) {
            for (int c = 0; c < 4; ++c) {
                win[r * 4 + c] = tap(ci, y0 - 1 + r, x0 - 1 + c);
            }
        }
        uint wbase = (ob * pc.cin + ci) * 9u * OCB;
        for (uint k = 0u; k < 9u; ++k) {
            uint ky = k / 3u;
            uint kx = k - 3u * ky;
            AT x00 = win[ky * 4u + kx];
            AT x01 = win[ky * 4u + kx + 1u];
            AT x10 = win[(ky + 1u) * 4u + kx];
            AT x11 = win[(ky + 1u) * 4u + kx + 1u];
            for (uint j = 0u; j < OCB; ++j) {
                AT w = AT(wt[wbase + k * OCB + j]);
                acc[j] = acc[j] + w * x00;
                acc[OCB + j] = acc[OCB + j] + w * x01;
                acc[2u * OCB + j] = acc[2u * OCB + j] + w * x10;
                acc[3u * OCB + j] = acc[3u * OCB + j] + w * x11;
            }
        }
    }

    uint h = pc.height;
    uint w = pc.width;
    for (uint j = 0u; j < OCB; ++j) {
        uint oc = ob * OCB + j;
        precise float v[4];
        for (uint p = 0u; p < 4u; ++p) {
            uint y = uint(y0) + (p >> 1u);
            uint x = uint(x0) + (p & 1u);
            float a = float(acc[p * OCB + j]);
            v[p] = a > 0.0 ? a : 0.0;
            bool inside = y < h && x < w;
            if (RESIDUAL && inside) {
                v[p] = v[p] + float(res[((oc % pc.res_c) * h + y) * w + x]);
            }
            if (WRITE_OUT && inside) {
                y_out[(oc * h + y) * w + x] = STORE(v[p]);
            }
        }
        if (POOL && uint(y0) + 1u < h && uint(x0) + 1u < w) {
            precise float pooled = ((v[0] + v[1]) + (v[2] + v[3])) * 0.25;
            y_pool[(oc * (h / 2u) + by) * (w / 2u) + bx] = STORE(pooled);
        }
    }
}
