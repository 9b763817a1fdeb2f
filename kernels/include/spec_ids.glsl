// Specialization-constant ids, one place for the kernels and the host: build.rs reads these
// lines into lfsn::kernels::spec_id (SPEC_RAYCAST_SHADING becomes spec_id::RAYCAST_SHADING).
// Ids are per kernel family; families may reuse a number.

#ifndef SPEC_IDS_GLSL
#define SPEC_IDS_GLSL

// Workgroup size (local_size_x_id / local_size_y_id).
#define SPEC_LOCAL_X 0
#define SPEC_LOCAL_Y 1
// include/volume.glsl: the volume's z chunks, and whether its words are 8-bit quads.
#define SPEC_VOLUME_CHUNKS 10
#define SPEC_VOLUME_QUADS 11
// conv3x3.comp
#define SPEC_CONV_POOL 3
#define SPEC_CONV_RESIDUAL 4
#define SPEC_CONV_WRITE_OUT 5
#define SPEC_CONV_RELU 7
#define SPEC_CONV_TILE_W 8
// raycast.comp: the effects a scene names, and the variants of its output.
#define SPEC_RAYCAST_CLIP_PLANES 12
#define SPEC_RAYCAST_SHADING 13
#define SPEC_RAYCAST_ISO 14
#define SPEC_RAYCAST_GI 15
#define SPEC_RAYCAST_LAYERED 16
#define SPEC_RAYCAST_PIXEL_LIST 17
#define SPEC_RAYCAST_LAYER_RAY_TERMINATION 18
#define SPEC_RAYCAST_LAYER_RANGES 19
#define SPEC_RAYCAST_SEEDED 20
// reproject.comp
#define SPEC_REPROJECT_CUBIC 2
#define SPEC_REPROJECT_ROW 3
#define SPEC_REPROJECT_BLOCK_ROWS 4
#define SPEC_REPROJECT_REFINE 5
// winograd.comp and winograd6.comp: the output transform's fused steps, the GEMM's lanes.
#define SPEC_WINOGRAD_POOL 0
#define SPEC_WINOGRAD_RESIDUAL 1
#define SPEC_WINOGRAD_WRITE_OUT 2
#define SPEC_WINOGRAD_RELU 3
#define SPEC_WINOGRAD_GEMM_LANES 8

#endif
