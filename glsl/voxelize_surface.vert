#version 460
// Surface voxelization of open meshes (no XOR fill: an unmatched crossing would flood the rest
// of its column). Each triangle is drawn as the axis-aligned box of the raster columns it may
// touch: lavapipe has no VK_EXT_conservative_rasterization, and a steep or edge-on triangle
// covers few or no column centres. The fragment shader then clips the triangle to its column
// exactly. Each draw has two instances, one per half of the boxes: vertex c of triangle t in
// instance h is corner 3h + c of t's box. This vertex's own corner comes in as an attribute;
// the triangle's three corners are pulled from the same vertex buffer bound as storage (float
// positions at the mesh's offset and stride), so that the fragment shader sees the whole
// triangle. Indexed meshes are drawn unindexed, one vertex per index: all three corners are
// then pulled through the index buffer, also bound as storage (the attribute, bound with
// stride 0, is ignored).
//
// A thin solid's mid-surface (src/passes/voxelize_surface.rs, `Voxelization`): only the faces
// whose counter-clockwise normal leans towards MID_SURFACE_LEAN are drawn, each moved by
// mid_surface_shift along its unit normal in object space (the others are put outside the
// viewport whole), and their boxes grown by THIN_MARGIN_VOXELS: the fragment shader sets the
// voxels whose sample point lies within half the thickness of the face.

layout(location = 0) in vec3 local_position;

layout(std430, set = 0, binding = 0) readonly buffer Vertices {
    float vertex_data[];
};

// The mesh's index buffer (16- or 32-bit indices in 32-bit words); the vertex buffer again
// when the mesh is not indexed (then never read).
layout(std430, set = 0, binding = 1) readonly buffer Indices {
    uint index_data[];
};

layout(push_constant) uniform Push {
    mat4 voxel_from_local; // object space -> (u, v, w) voxel coordinates
    vec2 raster;           // raster size in voxels (u, v)
    uint first_vertex;     // the draw's first vertex
    uint offset_floats;    // the mesh's vertex offset in the buffer, in floats
    uint stride_floats;    // its vertex stride, in floats
    uint thin_solid;       // 1: a thin solid's mid-surface; 0: every face as is
    float mid_surface_shift; // along the face's counter-clockwise unit normal, object units
    float thickness_voxels;  // the thin solid's thickness in voxels
    uint index_bits;       // 0: not indexed; 16 or 32: the index size
    uint first_index;      // the mesh's first index, counting from the buffer's start
    int base_vertex;       // added to each index
} pc;

layout(location = 0) flat out vec3 corner_a;
layout(location = 1) flat out vec3 corner_b;
layout(location = 2) flat out vec3 corner_c;
// A thin solid's half thickness in voxels (>= 0); -1 for a surface's face.
layout(location = 3) flat out float half_thickness;

// Box corners of the two triangles, in units of the box.
const vec2 BOX[6] = vec2[](vec2(0, 0), vec2(1, 0), vec2(0, 1), vec2(0, 1), vec2(1, 0), vec2(1, 1));
// Columns within this many voxels of the triangle's box are drawn too (the fragment shader
// decides): rounding in the corners must not drop a column the triangle touches.
const float MARGIN_VOXELS = 0.01;
// A thin solid's voxels lie up to half the thickness plus half the sample's offset range
// (below 0.5 + sqrt(3) / 2 in all) from its mid-surface face, along the face's normal: its
// boxes are grown by more than that.
const float THIN_MARGIN_VOXELS = 2.0;
// Must match MID_SURFACE_LEAN in src/passes/voxelize_surface.rs.
const vec3 MID_SURFACE_LEAN = vec3(0.40824829, 0.57735027, 0.70710678);

vec3 local_corner(uint vertex) {
    uint o = pc.offset_floats + vertex * pc.stride_floats;
    return vec3(vertex_data[o], vertex_data[o + 1], vertex_data[o + 2]);
}

// The vertex of the mesh's `i`-th index.
uint indexed_vertex(uint i) {
    uint at = pc.first_index + i;
    uint index = pc.index_bits == 16u
        ? (index_data[at >> 1] >> (16u * (at & 1u))) & 0xffffu
        : index_data[at];
    return uint(int(index) + pc.base_vertex);
}

vec3 to_voxels(vec3 local) {
    return (pc.voxel_from_local * vec4(local, 1.0)).xyz;
}

void main() {
    uint local_index = uint(gl_VertexIndex) - pc.first_vertex;
    uint first = pc.first_vertex + local_index / 3u * 3u;
    uint own = local_index % 3u;
    vec3 la, lb, lc;
    if (pc.index_bits == 0u) {
        la = own == 0u ? local_position : local_corner(first);
        lb = own == 1u ? local_position : local_corner(first + 1u);
        lc = own == 2u ? local_position : local_corner(first + 2u);
    } else {
        uint t = local_index / 3u * 3u;
        la = local_corner(indexed_vertex(t));
        lb = local_corner(indexed_vertex(t + 1u));
        lc = local_corner(indexed_vertex(t + 2u));
    }
    if (pc.thin_solid != 0u) {
        vec3 n = cross(lb - la, lc - la);
        float len = length(n);
        if (!(len > 0.0) || dot(n, MID_SURFACE_LEAN) <= 0.0) {
            // Not a mid-surface face (or no normal): every vertex of both halves lands here,
            // outside the viewport, so the triangle covers nothing.
            corner_a = corner_b = corner_c = vec3(0.0);
            half_thickness = 0.0;
            gl_Position = vec4(-2.0, -2.0, 0.5, 1.0);
            return;
        }
        vec3 shift = n * (pc.mid_surface_shift / len);
        la += shift;
        lb += shift;
        lc += shift;
    }
    corner_a = to_voxels(la);
    corner_b = to_voxels(lb);
    corner_c = to_voxels(lc);
    half_thickness = pc.thin_solid != 0u ? 0.5 * pc.thickness_voxels : -1.0;
    float margin = pc.thin_solid != 0u ? THIN_MARGIN_VOXELS : MARGIN_VOXELS;
    vec2 lo = floor(min(min(corner_a.xy, corner_b.xy), corner_c.xy) - margin);
    vec2 hi = floor(max(max(corner_a.xy, corner_b.xy), corner_c.xy) + margin) + 1.0;
    // Clamped to just outside the raster: the viewport clips the rest.
    lo = clamp(lo, vec2(-1.0), pc.raster + 1.0);
    hi = clamp(hi, vec2(-1.0), pc.raster + 1.0);
    vec2 g = mix(lo, hi, BOX[3 * gl_InstanceIndex + int(own)]);
    // Row j of the raster covers v in [j, j + 1): clip y = -1 is row 0.
    gl_Position = vec4(g / pc.raster * 2.0 - 1.0, 0.5, 1.0);
}
