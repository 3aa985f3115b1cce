#version 460
// Surface voxelization: OR in the slices the triangle meets within this fragment's column.
//
// Rule (the CPU reference, src/reference.rs, follows it): voxel (i, j, k) is set when the
// closed triangle meets [i, i+1] x [j, j+1] x [k, k+1). The depth range [w0, w1] of the
// triangle within the column's closed square sets slices floor(w0) to floor(w1). A flat
// surface thus sets the one voxel whose centre is nearest to it (ties go up, as the half-open
// intervals do), and a steep one sets the whole depth it spans within the column: no holes
// between neighbouring columns.
//
// The range is taken over the corners of the clipped polygon without building it (the CPU
// clips, Sutherland-Hodgman; arrays indexed in loops are slow on llvmpipe): the triangle's
// corners inside the square, the square's corners inside the triangle (depth from its plane),
// and the crossings of the triangle's edges with the square's sides.
//
// A thin solid's mid-surface is dithered (src/passes/voxelize_surface.rs, `dither_threshold`):
// the column's run is kept when the R3 lattice's point for (column, first slice) is under the
// face's keep fraction.

#extension GL_GOOGLE_include_directive : require
#include "slab_bits.glsl"

layout(location = 0) flat in vec3 corner_a;
layout(location = 1) flat in vec3 corner_b;
layout(location = 2) flat in vec3 corner_c;
layout(location = 3) flat in float keep_fraction;

// Steps of the R3 lattice in units of 2^-32 (DITHER_STEPS on the CPU).
const uvec3 DITHER_STEPS = uvec3(0xd1b54a33u, 0xabc98389u, 0x8cb92ba7u);

float w0 = 1e30;
float w1 = -1e30;

void include_depth(float w) {
    w0 = min(w0, w);
    w1 = max(w1, w);
}

bool in_square(vec2 p, vec2 lo) {
    return all(greaterThanEqual(p, lo)) && all(lessThanEqual(p, lo + 1.0));
}

// Where segment p-q crosses the square's sides x = lo.x, x = lo.x + 1 (axis 0) or the y ones
// (axis 1), within the square.
void edge_crossings(vec3 p, vec3 q, vec2 lo, int axis) {
    int other = 1 - axis;
    for (int side = 0; side < 2; ++side) {
        float bound = lo[axis] + float(side);
        float dp = p[axis] - bound, dq = q[axis] - bound;
        if (dp * dq > 0.0 || dp == dq) {
            continue; // both on one side, or parallel to it
        }
        vec3 x = mix(p, q, dp / (dp - dq));
        if (x[other] >= lo[other] && x[other] <= lo[other] + 1.0) {
            include_depth(x.z);
        }
    }
}

void main() {
    vec2 lo = floor(gl_FragCoord.xy);
    vec3 a = corner_a, b = corner_b, c = corner_c;
    if (in_square(a.xy, lo)) include_depth(a.z);
    if (in_square(b.xy, lo)) include_depth(b.z);
    if (in_square(c.xy, lo)) include_depth(c.z);
    edge_crossings(a, b, lo, 0);
    edge_crossings(a, b, lo, 1);
    edge_crossings(b, c, lo, 0);
    edge_crossings(b, c, lo, 1);
    edge_crossings(c, a, lo, 0);
    edge_crossings(c, a, lo, 1);
    // The square's corners inside the (non-degenerate) triangle, depth from its plane.
    vec2 ab = b.xy - a.xy, ac = c.xy - a.xy;
    float area = ab.x * ac.y - ab.y * ac.x;
    if (area != 0.0) {
        for (int k = 0; k < 4; ++k) {
            vec2 q = lo + vec2(k & 1, k >> 1);
            vec2 aq = q - a.xy;
            float s = (aq.x * ac.y - aq.y * ac.x) / area;
            float t = (ab.x * aq.y - ab.y * aq.x) / area;
            if (s >= 0.0 && t >= 0.0 && s + t <= 1.0) {
                include_depth(a.z + s * (b.z - a.z) + t * (c.z - a.z));
            }
        }
    }
    if (w0 > w1) {
        discard; // the triangle misses this column
    }
    // Clamped so that the int conversion is defined for any depth.
    int first = int(floor(clamp(w0, -2.0, 2048.0)));
    int last = int(floor(clamp(w1, -2.0, 2048.0)));
    if (keep_fraction < 1.0) {
        uvec3 point = uvec3(uvec2(lo), uint(first + 2));
        uint h = point.x * DITHER_STEPS.x + point.y * DITHER_STEPS.y + point.z * DITHER_STEPS.z;
        // 24 bits: exact in f32, as on the CPU.
        if (float(h >> 8u) * (1.0 / 16777216.0) >= keep_fraction) {
            discard;
        }
    }
    write_slices(first, last + 1);
}
