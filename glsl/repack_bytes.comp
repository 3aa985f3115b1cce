#version 460
// 128-bit slab texels -> R8_UINT layers: layer b holds slices 8b .. 8b + 7, slice 8b + i in
// bit i. One invocation reads one RGBA32UI texel and writes its 16 bytes, skipping layers
// beyond the grid's slices.
//
// The slicemap is the union of two slab images: this frame's (moving objects) and the cached
// one of static objects; the flags say which hold anything, so an empty one is not read.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(set = 0, binding = 0, rgba32ui) uniform readonly uimage2DArray frame_slabs;
layout(set = 0, binding = 1, r8ui) uniform writeonly uimage2DArray bytes;
layout(set = 0, binding = 2, rgba32ui) uniform readonly uimage2DArray static_slabs;

layout(push_constant) uniform Push {
    int slices;
    uint sources; // bit 0: frame slabs, bit 1: static slabs
} pc;

void main() {
    ivec3 p = ivec3(gl_GlobalInvocationID);
    ivec3 size = imageSize(frame_slabs);
    if (any(greaterThanEqual(p, size))) {
        return;
    }
    uvec4 texel = uvec4(0u);
    if ((pc.sources & 1u) != 0u) {
        texel |= imageLoad(frame_slabs, p);
    }
    if ((pc.sources & 2u) != 0u) {
        texel |= imageLoad(static_slabs, p);
    }
    for (int c = 0; c < 4; ++c) {
        for (int b = 0; b < 4; ++b) {
            int layer = p.z * 16 + c * 4 + b;
            if (layer < (pc.slices + 7) / 8) {
                imageStore(bytes, ivec3(p.xy, layer), uvec4((texel[c] >> uint(8 * b)) & 0xffu));
            }
        }
    }
}
