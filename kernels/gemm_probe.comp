#version 460
// variants: t4c4=TILES:4,CHANNELS:4 t4c8=TILES:4,CHANNELS:8
//
// The batched GEMM that Winograd F(m x m, 3x3) runs between its transforms, as a measurement
// (benches/gemm.rs): C[co][t] = sum over ci of A[co][ci] * B[ci][t], f32, every product and sum
// rounded. An invocation holds TILES columns t (64 apart) x CHANNELS rows co as accumulators;
// per 8 input channels each lane fetches one 4-vector of A and subgroupBroadcast hands them
// round, the way conv3x3.comp shares its weights; B is fetched per lane. Its GFLOP/s times the
// multiplies Winograd saves (2.25x for F(2x2), 4x for F(4x4)), less the transforms, against
// the direct kernel's rate, says whether Winograd can win on the device.

#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform samplerBuffer b_mat;  // [ci][t]
layout(set = 0, binding = 1) uniform samplerBuffer a_mat;  // [co / 4][ci], 4-vectors
layout(std430, set = 0, binding = 2) writeonly buffer C { float c_mat[]; };
layout(push_constant) uniform Push { uint cin; uint columns; } pc;

void main() {
    uint block = gl_WorkGroupID.y;
    uint t0 = gl_WorkGroupID.x * 64u * TILES + gl_LocalInvocationID.x;
    uint lane = gl_SubgroupInvocationID;
    precise vec4 acc[TILES][CHANNELS / 4];
    for (int i = 0; i < TILES; ++i) {
        for (int j = 0; j < CHANNELS / 4; ++j) acc[i][j] = vec4(0.0);
    }
    for (uint ci0 = 0u; ci0 < pc.cin; ci0 += 8u) {
        vec4 a[CHANNELS / 4];
        for (int j = 0; j < CHANNELS / 4; ++j) {
            a[j] = texelFetch(a_mat, int((block * (CHANNELS / 4) + j) * pc.cin + ci0 + lane));
        }
        for (uint k = 0u; k < 8u; ++k) {
            float b[TILES];
            for (int i = 0; i < TILES; ++i) {
                b[i] = texelFetch(b_mat, int((ci0 + k) * pc.columns + t0 + 64u * i)).x;
            }
            for (int j = 0; j < CHANNELS / 4; ++j) {
                vec4 w = subgroupBroadcast(a[j], k);
                for (int i = 0; i < TILES; ++i) acc[i][j] = acc[i][j] + w * b[i];
            }
        }
    }
    for (int i = 0; i < TILES; ++i) {
        for (int j = 0; j < CHANNELS / 4; ++j) {
            for (int q = 0; q < 4; ++q) {
                c_mat[(block * CHANNELS + 4 * j + q) * pc.columns + t0 + 64u * i] = acc[i][j][q];
            }
        }
    }
}
