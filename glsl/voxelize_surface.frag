#version 460
// Surface voxelization: OR in the slices the triangle meets within this fragment's column.
//
// Rule (the CPU reference, src/reference.rs, follows it): voxel (i, j, k) is set when the
// closed triangle meets [i, i+1] x [j, j+1] x [k, k+1). The triangle is clipped to the
// column's square; the clipped polygon's depth range [w0, w1] sets slices floor(w0) to
// floor(w1). A flat surface thus sets the one voxel whose centre is nearest to it (ties go up,
// as the half-open intervals do), and a steep one sets the whole depth it spans within the
// column: no holes between neighbouring columns.

#extension GL_GOOGLE_include_directive : require
#include "slab_bits.glsl"

layout(location = 0) flat in vec3 corner_a;
layout(location = 1) flat in vec3 corner_b;
layout(location = 2) flat in vec3 corner_c;

// A triangle clipped by four half-planes has at most 7 corners; room for rounding to add more.
const int MAX_CORNERS = 9;

// Keeps the part of the polygon where side * (p[axis] - bound) >= 0 (Sutherland-Hodgman).
void clip(inout vec3 poly[MAX_CORNERS], inout int n, int axis, float bound, float side) {
    vec3 kept[MAX_CORNERS];
    int m = 0;
    for (int k = 0; k < n; ++k) {
        vec3 s = poly[k];
        vec3 e = poly[(k + 1) % n];
        float ds = side * (s[axis] - bound);
        float de = side * (e[axis] - bound);
        if (ds >= 0.0 && m < MAX_CORNERS) {
            kept[m++] = s;
        }
        if ((ds >= 0.0) != (de >= 0.0) && m < MAX_CORNERS) {
            kept[m++] = mix(s, e, ds / (ds - de));
        }
    }
    poly = kept;
    n = m;
}

void main() {
    vec2 column = floor(gl_FragCoord.xy);
    vec3 poly[MAX_CORNERS];
    poly[0] = corner_a;
    poly[1] = corner_b;
    poly[2] = corner_c;
    int n = 3;
    clip(poly, n, 0, column.x, 1.0);
    clip(poly, n, 0, column.x + 1.0, -1.0);
    clip(poly, n, 1, column.y, 1.0);
    clip(poly, n, 1, column.y + 1.0, -1.0);
    if (n == 0) {
        discard;
    }
    float w0 = poly[0].z, w1 = poly[0].z;
    for (int k = 1; k < n; ++k) {
        w0 = min(w0, poly[k].z);
        w1 = max(w1, poly[k].z);
    }
    // Clamped so that the int conversion is defined for any depth.
    int first = int(floor(clamp(w0, -2.0, 2048.0)));
    int last = int(floor(clamp(w1, -2.0, 2048.0)));
    write_slices(first, last + 1);
}
