#version 460
// Surface voxelization: OR in the slices the triangle meets within this fragment's column.
//
// Rule (the CPU reference, src/tooling/reference/voxels.rs, follows it): voxel (i, j, k) is set
// when the closed triangle meets [i, i+1] x [j, j+1] x [k, k+1). The depth range [w0, w1] of
// the triangle within the column's closed square sets slices floor(w0) to floor(w1). A flat
// surface thus sets the one voxel whose centre is nearest to it (ties go up, as the half-open
// intervals do), and a steep one sets the whole depth it spans within the column: no holes
// between neighbouring columns.
//
// The range is taken over the corners of the clipped polygon without building it (the CPU
// clips, Sutherland-Hodgman; arrays indexed in loops are slow on llvmpipe): the triangle's
// corners inside the square, the square's corners inside the triangle (depth from its plane),
// and the crossings of the triangle's edges with the square's sides.
//
// A thin solid's mid-surface face sets instead each voxel of the column whose sample point
// lies within half the thickness of the face's plane, its foot on the plane inside the face
// (src/passes/voxelize_surface.rs, `Voxelization::ThinSolid`; the CPU follows it in
// `add_thin_solid_face`). The sample point is the voxel's centre moved along the face normal's
// dominant axis by `sample_shift`, under 1/(2q) voxel for the face's jitter divisor q (below;
// no move for q = 0), the same along each line of voxels on that axis.

#extension GL_GOOGLE_include_directive : require
#include "slab_bits.glsl"

layout(location = 0) flat in vec3 corner_a;
layout(location = 1) flat in vec3 corner_b;
layout(location = 2) flat in vec3 corner_c;
layout(location = 3) flat in float half_thickness;

// Steps of the R2 lattice in units of 2^-32 (SAMPLE_OFFSET_STEPS on the CPU).
const uvec2 SAMPLE_OFFSET_STEPS = uvec2(0xc13fa9a9u, 0x91e10da5u);
// The jitter divisor's denominators and tolerance (JITTER_DENOMINATORS, JITTER_TOLERANCE on
// the CPU).
const int JITTER_DENOMINATORS = 6;
const float JITTER_TOLERANCE = 0.2;
// Slices a fragment can hold.
const int SLICES = 128 * ATTACHMENTS;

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

// The sample offset in [0, 1) of the line of voxels at indices `line` on the two axes across
// it, in steps of 2^-24 (exact in f32, as on the CPU's `sample_offset`).
float sample_offset(uvec2 line) {
    uvec2 steps = line * SAMPLE_OFFSET_STEPS;
    return float((steps.x + steps.y) >> 8u) * (1.0 / 16777216.0);
}

uint greatest_common_divisor(uint a, uint b) {
    for (int i = 0; i < 8 && b != 0u; ++i) {
        uint r = a % b;
        a = b;
        b = r;
    }
    return a;
}

// A thin solid's face's jitter (`Jitter` on the CPU): the divisor q (0: no jitter), the block
// of lines that share a lattice point, and the slopes less p / q (for q > 1, else 0).
struct Jitter {
    uint divisor;
    uvec2 block;
    vec2 residuals;
};

// A thin solid's face's jitter (`jitter` on the CPU), from its slopes (dw/du, dw/dv of its
// plane along the dominant axis, in voxels): its divisor, the least q in 1 ..
// JITTER_DENOMINATORS whose multiples of both slopes lie within JITTER_TOLERANCE of whole
// numbers p (0 when none does); the block of lines that share a lattice point: q lines along
// the first axis whose p is prime to q (each of the q phases once), else q x q; and with
// q > 1 the residuals (q = 1 keeps the lattice as it is: see `jitter` on the CPU).
Jitter jitter(vec2 slopes) {
    uint divisor = 0u;
    for (int q = JITTER_DENOMINATORS; q >= 1; --q) {
        vec2 x = float(q) * slopes;
        vec2 off = abs(x - round(x));
        if (max(off.x, off.y) <= JITTER_TOLERANCE) {
            divisor = uint(q);
        }
    }
    Jitter j;
    j.divisor = divisor;
    j.block = uvec2(1u);
    j.residuals = vec2(0.0);
    if (divisor > 1u) {
        vec2 whole = round(float(divisor) * slopes);
        uvec2 p = uvec2(abs(whole)) % divisor;
        bool prime_u = greatest_common_divisor(divisor, p.x) == 1u;
        bool prime_v = greatest_common_divisor(divisor, p.y) == 1u;
        j.block = prime_u ? uvec2(divisor, 1u) : (prime_v ? uvec2(1u, divisor) : uvec2(divisor));
        j.residuals = slopes - whole / float(divisor);
    }
    return j;
}

// How far the sample points of line `line` move along the dominant axis, in voxels (the CPU's
// `sample_shift`): with divisor q, the lattice point of the line's block, plus the drift of the
// crossings' phase within 1/q (the slopes' residuals against p / q times the line's indices,
// times q), less the whole number nearest to that sum at the block's centre line, divided by
// q; none for q = 0.
float sample_shift(uvec2 line, Jitter face_jitter) {
    float shift = 0.0;
    if (face_jitter.divisor > 0u) {
        float q = float(face_jitter.divisor);
        uvec2 block = line / face_jitter.block;
        float lattice = sample_offset(block) - 0.5;
        // The block's centre line decides the wrap, so that the block's q phases stay 1/q apart.
        vec2 centre = vec2(block * face_jitter.block) + 0.5 * vec2(face_jitter.block - 1u);
        vec2 residuals = face_jitter.residuals;
        float wrap = round(lattice + q * dot(residuals, centre));
        shift = (lattice + q * dot(residuals, vec2(line)) - wrap) / q;
    }
    return shift;
}

// Twice the signed area of (p, q, r): which side of p-q the point r lies on.
float edge_side(vec2 p, vec2 q, vec2 r) {
    return (q.x - p.x) * (r.y - p.y) - (q.y - p.y) * (r.x - p.x);
}

// A thin solid's mid-surface face: the voxels of column `lo` whose sample point lies within
// half_thickness of the face's plane, their foot on the plane inside the face (closed).
void write_thin_solid_samples(vec2 lo) {
    vec3 a = corner_a, b = corner_b, c = corner_c;
    vec3 normal = cross(b - a, c - a);
    float len = length(normal);
    if (!(len > 0.0)) {
        discard; // no plane: the CPU skips it too
    }
    vec3 n = normal / len;
    vec3 m = abs(n);
    // How far along n a voxel centre may lie from the plane and still have a sample within it.
    float reach = half_thickness + 0.5;
    vec2 centre = lo + 0.5;
    float w_lo = min(min(a.z, b.z), c.z) - reach, w_hi = max(max(a.z, b.z), c.z) + reach;
    if (m.z > 1e-6) {
        // Where the column's centre line is within `reach` of the plane.
        float w_plane = (dot(n, a) - n.x * centre.x - n.y * centre.y) / n.z;
        float w_reach = reach / m.z;
        w_lo = max(w_lo, w_plane - w_reach);
        w_hi = min(w_hi, w_plane + w_reach);
    }
    // One slice more each way than the centres' range, clamped to the slabs: the loop's bounds.
    int k0 = max(int(floor(clamp(w_lo - 0.5, -2.0, 2048.0))) - 1, 0);
    int k1 = min(int(ceil(clamp(w_hi - 0.5, -2.0, 2048.0))) + 1, SLICES - 1);
    // n's largest axis: the voxels on a line along it share a sample offset. The foot's inside
    // test is in the plane of the two others (pc2: `pc` is the push constants).
    int dominant = m.x >= m.y && m.x >= m.z ? 0 : (m.y >= m.z ? 1 : 2);
    int u = dominant == 0 ? 1 : 0;
    int v = dominant == 2 ? 1 : 2;
    vec2 slopes = -vec2(n[u], n[v]) / n[dominant];
    Jitter face_jitter = jitter(slopes);
    vec2 pa = vec2(a[u], a[v]), pb = vec2(b[u], b[v]), pc2 = vec2(c[u], c[v]);
    uint words[4 * ATTACHMENTS];
    for (int i = 0; i < 4 * ATTACHMENTS; ++i) {
        words[i] = 0u;
    }
    bool any = false;
    for (int k = k0; k <= k1; ++k) {
        ivec3 voxel = ivec3(ivec2(lo), k);
        vec3 p = vec3(voxel) + 0.5;
        p[dominant] += sample_shift(uvec2(voxel[u], voxel[v]), face_jitter);
        float e = dot(n, p - a);
        if (abs(e) >= half_thickness) {
            continue;
        }
        vec3 foot = p - n * e;
        vec2 f = vec2(foot[u], foot[v]);
        float s0 = edge_side(pa, pb, f), s1 = edge_side(pb, pc2, f), s2 = edge_side(pc2, pa, f);
        bool inside = (s0 >= 0.0 && s1 >= 0.0 && s2 >= 0.0)
            || (s0 <= 0.0 && s1 <= 0.0 && s2 <= 0.0);
        if (inside) {
            words[k >> 5] |= 1u << uint(k & 31);
            any = true;
        }
    }
    if (!any) {
        discard;
    }
    write_slab_words(words);
}

void main() {
    vec2 lo = floor(gl_FragCoord.xy);
    if (half_thickness >= 0.0) {
        write_thin_solid_samples(lo);
        return;
    }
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
    write_slices(first, last + 1);
}
