// The cosine estimator: the cosine-weighted fraction of the hemisphere around n that is
// visible within 2R, the quantity ray-traced AO computes, read from the slicemap's voxels.
//
// Directions: fixed directions in the pixel's tangent frame, a spherical Fibonacci set of
// N = DIRECTIONS x DIRECTION_PHASES mapped to the cosine-weighted hemisphere (direction k:
// u = (k + 1/2) / N, radius sqrt(u) on the unit disk at the golden angle times k, lifted to the
// hemisphere). A pixel of phase j (its place in its block of the pass's output: 4x4 pixels, 16
// phases, at full resolution; 2x2, 4 phases, at half) marches the directions
// slicemap_ao_cosine_index(i, j), i < DIRECTIONS, one of each run of DIRECTION_PHASES, each of
// weight 1 / DIRECTIONS: the AO is the share of them that reach 2R unblocked, and the resolve
// or upsample (upsample.comp), weighting each phase alike, averages a block's subsets into the
// whole set. The set is the same every frame: nothing to rotate, nothing for TAA to hide.
//
// March: STEPS point samples per direction, at t = 2R (s + 1) / STEPS (a voxel apart: half a
// voxel apart measured worse, its extra samples catching more of the voxels' staircase
// around the true surfaces than they catch of thin gaps), each reading the occupancy of the
// voxel it lies in. A direction stops at its first filled voxel (on lavapipe the loop ends
// when all lanes of a group have).
//
// Self-occlusion: the march starts half the voxel's extent along n, (|n.u| + |n.v| + |n.w|) /
// 2, and 1/256 voxel above p (a solid's own voxels, filled by their centres, lie below that),
// and a filled voxel blocks only when its centre lies more than the whole extent above p's
// tangent plane (slicemap_ao_cosine_blocks): an open surface's own voxels (every voxel it
// meets) and a thin solid's (its thickened mid-surface) lie within that. An open plane of any
// orientation reads exactly 1, while a solid that rises from the surface (a kerb 0.15 high
// beside a road, 1.2 voxels) blocks with its voxels above that. (Starting the march the whole
// extent above p, every filled voxel blocking, leaves out more of such solids:
// docs/performance-notes.md.)
//
// Reads: each direction keeps the brick texel it read last and reads another only when a
// sample leaves it. Of a brick's window layers it reads the one in which the sample sits
// lowest when the direction climbs along w, highest when it descends (with overlapping
// windows), so that a direction stays in one texel longer.

#include "slicemap_ao_directions.glsl"

// Whether voxel v is filled, reading its brick texel unless it is the one `cached` names
// (updated). `layer_back`: read the slice from this many layers below its own (see above).
bool voxel_filled(ivec3 v, int layer_back, ivec3 size, inout int cached, inout uvec4 texel,
                  inout uint loads) {
    const ivec2 BRICK_LOG = ivec2(findLSB(BRICK_X), findLSB(BRICK_Y));
    const int STRIDE_LOG = findLSB(WINDOW_STRIDE);
    // Below the grid: layer -1, which fetch_window reads as empty (as it does bricks and
    // layers past the grid's).
    int layer = v.z < 0 ? -1 : max((v.z >> STRIDE_LOG) - layer_back, 0);
    ivec2 brick = v.xy >> BRICK_LOG;
    int key = (layer * size.y + brick.y) * size.x + brick.x;
    if (key != cached) {
        cached = key;
        texel = fetch_window(brick, layer, size, loads);
    }
    ivec2 within = v.xy & ivec2(BRICK_X - 1, BRICK_Y - 1);
    int bit = ((within.y * BRICK_X + within.x) * WINDOW_BITS + v.z - layer * WINDOW_STRIDE) & 127;
    return ((texel[bit >> 5] >> uint(bit & 31)) & 1u) != 0u;
}

// Cosine-weighted visibility within 2R of the point p (voxels) with unit normal n (grid
// axes), over the directions of `phase` (see above), on a grid of `size` (bricks
// along u, v; window layers). `bent`: the sum of the unblocked directions (zero when none is).
float cosine_ao(vec3 p, vec3 n, int phase, ivec3 size, inout uint loads, out vec3 bent) {
    vec3 t, b;
    slicemap_ao_tangent_frame(n, t, b);
    vec3 o = p + slicemap_ao_cosine_lift(n) * n;
    const float REACH_LENGTH = 2.0 * RADIUS;
    const float STEP = REACH_LENGTH / float(STEPS);
    bent = vec3(0.0);
    ivec2 columns = size.xy * ivec2(BRICK_X, BRICK_Y);
    int slices = size.z * WINDOW_STRIDE;
    // The march's ball wholly outside the grid: nothing can block. (This also keeps the
    // integer conversions below within range for points far from the grid.)
    float ball = REACH_LENGTH + 1.0;
    if (any(lessThan(o + ball, vec3(0.0))) || any(greaterThan(o - ball, vec3(columns, slices)))) {
        bent = n;
        return 1.0;
    }
    int visible = 0;
    for (int k = 0; k < DIRECTIONS; ++k) {
        int index = slicemap_ao_cosine_index(k, phase % DIRECTION_PHASES, DIRECTION_PHASES);
        vec3 d = slicemap_ao_cosine_direction(index, DIRECTIONS * DIRECTION_PHASES, t, b, n);
        // Descending along w with overlapping windows: read each slice from the layer below.
        int layer_back = d.z < 0.0 ? LAYER_STEP - 1 : 0;
        vec3 step = d * STEP;
        vec3 q = o;
        int cached = -1;
        uvec4 texel = uvec4(0u);
        bool blocked = false;
        for (int s = 0; s < STEPS; ++s) {
            q += step;
            ivec3 v = ivec3(floor(q));
            blocked = voxel_filled(v, layer_back, size, cached, texel, loads)
                && slicemap_ao_cosine_blocks(v, p, n);
            if (blocked) {
                break;
            }
        }
        if (!blocked) {
            visible += 1;
            bent += d;
        }
    }
    return float(visible) / float(DIRECTIONS);
}
