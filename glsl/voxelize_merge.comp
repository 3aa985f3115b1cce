#version 460
// Union of overlap layers: OR one layer's XOR-filled slabs (scratch) into the slicemap.
// XOR alone would give the symmetric difference of interpenetrating solids.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(set = 0, binding = 0, rgba32ui) uniform uimage2DArray slabs;
layout(set = 0, binding = 1, rgba32ui) uniform readonly uimage2DArray scratch;

// The rectangle merged: the region voxelized (the whole raster, or a band or tile of a
// cascade level); texels outside it hold other frames' data in the scratch.
layout(push_constant) uniform Push {
    ivec2 offset;
    ivec2 extent;
} pc;

void main() {
    ivec3 local = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(local.xy, pc.extent))) {
        return;
    }
    ivec3 p = ivec3(local.xy + pc.offset, local.z);
    ivec3 size = imageSize(slabs);
    if (any(greaterThanEqual(p, size))) {
        return;
    }
    imageStore(slabs, p, imageLoad(slabs, p) | imageLoad(scratch, p));
}
