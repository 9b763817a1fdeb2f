#version 460
//
// The SSIM map (Wang et al. 2004) of two RGBA images on the 0-255 scale: per valid position
// (where the 11 x 11 Gaussian window fits) and RGB channel (gl_GlobalInvocationID.z), the five
// local moments and the SSIM value. The window is applied separably inside each invocation:
// for each window row j, r = sum_i g[i] * v (i ascending), then m = m + g[j] * r (j ascending),
// f32, each product and sum rounded; the Rust twin (src/eval/ssim_gpu.rs) follows the same
// order. The final division is the only operation Vulkan does not fix exactly.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(std430, set = 0, binding = 0) readonly buffer A { vec4 img_a[]; };
layout(std430, set = 0, binding = 1) readonly buffer B { vec4 img_b[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Map { float ssim_map[]; };

layout(push_constant) uniform Push {
    uint width;
    uint height;
    float c1;      // (0.01 * 255)^2, from the host so both sides hold the same f32
    float c2;      // (0.03 * 255)^2
    float g[11];   // the normalised Gaussian window
} pc;

void main() {
    uint ow = pc.width - 10u;
    uint oh = pc.height - 10u;
    uvec3 id = gl_GlobalInvocationID;
    if (id.x >= ow || id.y >= oh) return;
    uint c = id.z;
    precise float mx = 0.0, my = 0.0, mxx = 0.0, myy = 0.0, mxy = 0.0;
    for (uint j = 0u; j < 11u; ++j) {
        precise float rx = 0.0, ry = 0.0, rxx = 0.0, ryy = 0.0, rxy = 0.0;
        for (uint i = 0u; i < 11u; ++i) {
            uint p = (id.y + j) * pc.width + id.x + i;
            precise float x = img_a[p][c] * 255.0;
            precise float y = img_b[p][c] * 255.0;
            float w = pc.g[i];
            rx = rx + w * x;
            ry = ry + w * y;
            rxx = rxx + w * (x * x);
            ryy = ryy + w * (y * y);
            rxy = rxy + w * (x * y);
        }
        float wj = pc.g[j];
        mx = mx + wj * rx;
        my = my + wj * ry;
        mxx = mxx + wj * rxx;
        myy = myy + wj * ryy;
        mxy = mxy + wj * rxy;
    }
    precise float vx = mxx - mx * mx;
    precise float vy = myy - my * my;
    precise float cov = mxy - mx * my;
    precise float num = (2.0 * mx * my + pc.c1) * (2.0 * cov + pc.c2);
    precise float den = (mx * mx + my * my + pc.c1) * (vx + vy + pc.c2);
    ssim_map[(c * oh + id.y) * ow + id.x] = num / den;
}
