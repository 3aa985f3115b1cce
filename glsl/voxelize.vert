#version 460
// Orthographic projection of one object onto the slicemap's (u, v) raster. Depth is not left
// to the rasterizer: it travels as a varying in voxel units, so no near or far plane can clip
// a mesh and break its parity.

layout(location = 0) in vec3 local_position;

layout(push_constant) uniform Push {
    mat4 voxel_from_local; // object space -> (u, v, w) voxel coordinates
    vec2 raster;           // raster size in voxels (u, v)
} pc;

layout(location = 0) noperspective out float depth_voxels;

void main() {
    vec3 g = (pc.voxel_from_local * vec4(local_position, 1.0)).xyz;
    depth_voxels = g.z;
    // Row j of the raster covers v in [j, j + 1): clip y = -1 is row 0.
    gl_Position = vec4(g.xy / pc.raster * 2.0 - 1.0, 0.5, 1.0);
}
