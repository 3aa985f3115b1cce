#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// COUNT_LOADS (0 or 1, defined by build.rs): the instrumented variant, which counts slicemap
// loads into `counter`. BENT_NORMALS (defined as 1 by build.rs for a module of its own): the
// variant that also writes the bent normal (see below) to colour attachment 1.
#ifndef BENT_NORMALS
#define BENT_NORMALS 0
#endif
// COSINE (defined as 1 by build.rs for modules of their own): the cosine estimator
// (ao_cosine.glsl) in place of the tangent sphere's.
#ifndef COSINE
#define COSINE 0
#endif
// Volumetric ambient occlusion from the brick slicemap (Cox and Kautz; volumetric AO after
// Szirmay-Kalos et al. 2010): the empty fraction of the tangent sphere of radius R whose
// centre sits R (plus a half-voxel offset, see below) above the shaded point along its normal.
//
// Dense sampling: every slicemap column (u, v) whose centre lies within R of the sphere's
// centre contributes its chord through the sphere, [c.w - h, c.w + h] with h^2 = R^2 - d^2.
// Voxels are boxes along w and points in (u, v): a filled voxel k contributes its overlap with
// the chord. The estimate is continuous in the sphere's centre (a column enters with a chord of
// zero length, a voxel with zero overlap), so AO does not jump as the centre crosses voxels.
//
// The layout (src/passes/repack.rs): one RGBA32UI texel holds a brick of BRICK_X x BRICK_Y
// columns, WINDOW_BITS consecutive slices of each; window layer L starts at slice
// L * WINDOW_STRIDE (windows overlap when the stride is half the width). A pixel reads the
// WINDOWS layers L0, L0 + WINDOW_BITS / WINDOW_STRIDE, ... from L0 = floor((c.w - R) / stride):
// together they hold every slice of the sphere's w extent, for every column, so a brick costs
// WINDOWS loads at most and the loop bounds come from R alone (specialization constants), never
// from the pixel's data.
//
// The offset: voxel k is filled when its centre is inside a solid, so filled boxes may stick
// out of the true surface by up to half a voxel along w. Lifting the sphere by half a voxel
// along the normal keeps them out of it (an open plane of any orientation gives exactly 1) and
// leaves room for depth-reconstruction error; surfaces the sphere should touch are unchanged
// when they are perpendicular to the shaded surface (the wall profile).
//
// Bent normals: the unit vector from the point the lifted sphere touches, c - R n, to the
// centroid of the sphere's empty part. The sphere's own first moment about c is zero, so the
// empty part's is minus the filled part's: each column adds its filled overlap times its (u, v)
// offset from c, and along w the filled voxels' moments about c.w (the sum of their indices
// from per-bit-plane popcounts, less the parts of the end voxels outside the chord). With E the
// empty length summed, E (centroid - (c - R n)) = E R n - (filled moment): n where nothing is
// filled, and n where (almost) nothing is empty. Written in world space.

layout(set = 0, binding = 0) uniform sampler2D depth_image;
layout(set = 0, binding = 1) uniform sampler2D normal_image;
// The repacked slicemap's RGBA32UI texels, texel (layer * bricks_v + brick.y) * bricks_u +
// brick.x (a uniform texel buffer: see docs/performance.md).
layout(set = 0, binding = 2) uniform usamplerBuffer slicemap;
// Only written with COUNT_LOADS: [0] slicemap loads, [1] pixels sampled; per pixel the sphere's
// centre and 1 + its loads, (c.u, c.v, c.w, 1 + loads) (left as the host cleared it, 0, for
// pixels that see no geometry or have no finite centre).
#if COUNT_LOADS
layout(set = 0, binding = 3, std430) buffer LoadCounter {
    uint totals[4];
    vec4 per_pixel[];
} counter;
#endif

layout(push_constant) uniform Push {
    mat4 voxel_from_ndc;   // (ndc.x, ndc.y, depth, 1) -> homogeneous (u, v, w) voxel coordinates
    mat3 grid_from_normal; // the normal image's space (world or view) -> (u, v, w) directions
    float far_depth;       // the depth of "no geometry": 0 with reversed Z, 1 without
    int bricks_u;          // the slicemap's size: bricks along u and v, window layers
    int bricks_v;
    int layers;
} pc;

// The normal image's encoding: 0 xyz signed, 1 xyz unorm (n * 0.5 + 0.5), 2 octahedral.
layout(constant_id = 0) const uint ENCODING = 0u;
// R in voxels, and the extra lift of the sphere's centre along the normal, in voxels (this
// draw's level's: src/passes/ao.rs, sphere_lift_voxels).
layout(constant_id = 1) const float RADIUS = 4.0;
layout(constant_id = 2) const float OFFSET = 0.50390625;
// The brick layout.
layout(constant_id = 3) const int BRICK_X = 4;
layout(constant_id = 4) const int BRICK_Y = 2;
layout(constant_id = 5) const int WINDOW_BITS = 16;
layout(constant_id = 6) const int WINDOW_STRIDE = 8;
// Layers a pixel reads per brick: ceil((WINDOW_STRIDE + 2R) / WINDOW_BITS).
layout(constant_id = 7) const int WINDOWS = 1;
// Bricks per axis that the columns within R of any centre can touch.
layout(constant_id = 8) const int BRICKS_U = 3;
layout(constant_id = 9) const int BRICKS_V = 5;
// Columns per axis around floor(c) that can lie within R: floor(c) - REACH .. floor(c) + REACH,
// REACH = ceil(R + 0.5) - 1.
layout(constant_id = 10) const int REACH = 4;
// The cosine estimator's directions and samples per direction (ao_cosine.glsl).
layout(constant_id = 11) const int DIRECTIONS = 16;
layout(constant_id = 18) const int STEPS = 16;
// Half-resolution AO (2): each pixel of the target stands for a 2x2 block of the depth image,
// represented by its nearest sample; the output is (AO, the sample's tangent plane: n . p and
// octahedral n) for the upsample.
layout(constant_id = 12) const int SCALE = 1;
// The output is samples (1: AO and the tangent plane, as at half resolution) that a compute
// pass turns into the target (upsample.comp): at half resolution, and for the cosine estimator,
// whose blocks of pixels march DIRECTION_PHASES interleaved subsets of its directions (16 over
// 4x4 pixels at full resolution, 4 over 2x2 at half; else 1).
layout(constant_id = 19) const int WRITES_SAMPLES = 0;
layout(constant_id = 20) const int DIRECTION_PHASES = 1;
// The bent normal's output encoding: 0 xyz (float formats), 2 octahedral (two channels).
layout(constant_id = 13) const uint BENT_ENCODING = 0u;
// The world axis (0 x, 1 y, 2 z) of the slicemap's w; u and v are the next two, cyclically.
layout(constant_id = 14) const uint DEPTH_AXIS = 1u;
// Multi-bounce (see include/slicemap_ao_multi_bounce.glsl): the albedo, or negative for none. Applied here, or by
// the upsample to its output when the output is samples.
layout(constant_id = 15) const float ALBEDO = -1.0;

// Cascades (src/cascade.rs): this draw's level (-1: a single grid, none of what follows) and
// how many levels there are. Each level's draw adds its AO weighted by its share of the pixel
// to the target (additive blending, cleared to 0): with a_j in [0, 1] rising from 0 at level
// j's window border (less the sphere) to 1 a band further in, level l's share is
// a_l * prod_{j < l} (1 - a_j), and the last level also adds prod_j (1 - a_j) times 1 (no level
// holds the sphere: unoccluded). Every a_j is continuous in the shaded point, so the blend is:
// across a border AO moves from one level's to the next's at most |dp| / band.
layout(constant_id = 16) const int CASCADE_LEVEL = -1;
layout(constant_id = 17) const int CASCADE_LEVELS = 0;
struct CascadeLevel {
    vec4 from_level0; // level j's window voxels from level 0's: p_j = p_0 * w + xyz
    vec4 extent_band; // the window's voxels along u, v, w; the band, in its voxels
    ivec4 wrap;       // xy: storage brick of the window's first brick; z: the window's sides
                      // past the scene's bounds (slicemap_ao_level_share); w: the sphere's
                      // lift there, in 1/256 of its voxels (OFFSET of its own draw)
};
layout(set = 0, binding = 4, std430) readonly buffer Cascade {
    CascadeLevel level[6];
} cascade;

// The plane the half-resolution output gives for a pixel that sees no geometry: far from any
// point, so that the upsample never takes it.
const vec3 NO_SURFACE = vec3(1.0e30, 0.0, 0.0);

#include "slicemap_ao_cascade.glsl"
#include "slicemap_ao_multi_bounce.glsl"
#include "normals.glsl"

const int WORDS = (WINDOWS * WINDOW_BITS + 31) / 32;
const int LAYER_STEP = WINDOW_BITS / WINDOW_STRIDE;
const uint WINDOW_MASK = 0xffffffffu >> uint(32 - WINDOW_BITS);

// The column loop: every brick's windows are fetched first, then the columns visited row by
// row, each row only over the columns some centre in floor(c)'s cell can reach: 69 columns at
// R = 4 voxels, where a loop over the bricks' columns visits 120 (3 x 5 bricks of 4 x 2), every
// one of which runs on lavapipe, which masks rather than branches. A brick's row is
// BRICK_ROW_WORDS whole words (every layout's BRICK_X * WINDOW_BITS is a multiple of 32, see
// src/passes/repack.rs); a row across the bricks, ROW_WORDS; the columns floor(c.u) - REACH ..
// + REACH (SPAN) of a row, shifted to start at bit 0, SPAN_WORDS.
const int SPAN = 2 * REACH + 1;
const int BRICK_ROW_WORDS = BRICK_X * WINDOW_BITS / 32;
const int ROW_WORDS = BRICKS_U * BRICK_ROW_WORDS;
const int SPAN_WORDS = (SPAN * WINDOW_BITS + 31) / 32;
const int MAX_WORD_SHIFT = ((BRICK_X - 1) * WINDOW_BITS) >> 5;
#if BENT_NORMALS
// The bit-sliced counter's levels (add_kept): it holds up to 2^COUNTER_LEVELS - 1 words
// between read-outs. A pixel counts at most MAX_COUNTED_WORDS words (a row's words with one
// window, else its columns'). Chosen by timing on lavapipe (docs/bent-normals.md), not by a
// model: seven levels where that is more than 63 (K = 8, about 230 words, read out every 127;
// K = 4 with 2 x 2 bricks, 69), five where it is fewer (K = 4 with 4 x 2 bricks, 39 words:
// read out at 31 and at the end), which timed faster there than four or seven.
const int MAX_COUNTED_WORDS = SPAN * (WINDOWS == 1 ? SPAN_WORDS : SPAN);
const int MAX_COUNTER_LEVELS = 7;
const int COUNTER_LEVELS = MAX_COUNTED_WORDS > 63 ? MAX_COUNTER_LEVELS : 5;
#endif

layout(location = 0) out vec4 out_ao;

// When the output is samples, what the upsample needs of one besides its AO: its tangent
// plane, (n . p, octahedral n), with p in level 0's voxels and n in the grid's axes (else
// nothing: the target keeps only the AO, and lavapipe computes what it drops).
vec3 sample_plane(vec3 n, vec3 p) {
    vec3 plane = vec3(0.0);
    if (WRITES_SAMPLES == 1) {
        plane = vec3(dot(n, p), octahedral_encode(n));
    }
    return plane;
}
#if BENT_NORMALS
layout(location = 1) out vec4 out_bent;

// Grid (u, v, w) directions to world (x, y, z).
vec3 world_from_grid(vec3 g) {
    vec3 world;
    world[(DEPTH_AXIS + 1u) % 3u] = g.x;
    world[(DEPTH_AXIS + 2u) % 3u] = g.y;
    world[DEPTH_AXIS] = g.z;
    return world;
}

// The bent-normal attachment's value for a unit world vector.
vec4 encode_bent(vec3 b) {
    return BENT_ENCODING == 2u ? vec4(octahedral_encode(b), 0.0, 0.0) : vec4(b, 0.0);
}
#endif

// Bit `bit` of a column's window words.
float bit_at(uint words[WORDS], int bit) {
    return float((words[bit >> 5] >> uint(bit & 31)) & 1u);
}

// Word q of a column's window words with only slices r0 .. r1 (inclusive, 0 <= r0 <= r1 <
// 32 * WORDS) kept.
uint kept_word(uint words[WORDS], int q, int r0, int r1) {
    int lo = clamp(r0 - 32 * q, 0, 32), hi = clamp(r1 + 1 - 32 * q, 0, 32);
    uint below_hi = hi >= 32 ? 0xffffffffu : ((1u << uint(hi)) - 1u);
    uint below_lo = lo >= 32 ? 0xffffffffu : ((1u << uint(lo)) - 1u);
    return words[q] & below_hi & ~below_lo;
}

// Filled slices r0 .. r1 of a column's window words.
int count_bits(uint words[WORDS], int r0, int r1) {
    int count = 0;
    for (int q = 0; q < WORDS; ++q) {
        count += bitCount(kept_word(words, q, r0, r1));
    }
    return count;
}

#if BENT_NORMALS
// The sum, over the `field`-bit-wide fields of `bits` (8, 16 or 32), of the indices of their
// set bits within the field: bit p of each index, counted per bit plane.
int field_index_sum(uint bits, int field) {
    int sum = bitCount(bits & 0xaaaaaaaau);
    if (field > 2) sum += 2 * bitCount(bits & 0xccccccccu);
    if (field > 4) sum += 4 * bitCount(bits & 0xf0f0f0f0u);
    if (field > 8) sum += 8 * bitCount(bits & 0xff00ff00u);
    if (field > 16) sum += 16 * bitCount(bits & 0xffff0000u);
    return sum;
}

// The sum of the indices of the filled slices r0 .. r1 of a column's window words.
int filled_index_sum(uint words[WORDS], int r0, int r1) {
    int sum = 0;
    for (int q = 0; q < WORDS; ++q) {
        uint kept = kept_word(words, q, r0, r1);
        sum += field_index_sum(kept, 32) + 32 * q * bitCount(kept);
    }
    return sum;
}
#endif

#if BENT_NORMALS
// Whether a column's kept slices go through the bit-sliced counter (add_kept): when they fit
// one word; and the width of a column's field in the counted words.
const bool COUNTED = WORDS == 1;
const int COUNTED_FIELD = WINDOWS == 1 ? WINDOW_BITS : 32;
#endif

// What the columns add up to: half chords (the sphere's volume), their filled parts, and with
// bent normals the filled part's moments.
struct ColumnSums {
    float total;
    float occupied;
#if BENT_NORMALS
    vec2 filled_uv;
    ivec2 index_and_count; // filled slices' index sum and count (one word: add_kept's)
    float end_moment; // the moment about cw of the end voxels' parts outside the chords
    // With a column's slices in one word the callers count the columns' kept bits here
    // (add_kept): with one window a column gathered into whole words (a row's, COUNTED_FIELD
    // bits a column), with several a column's word as it is. The kept_words words added
    // since the last read-out are, per bit position, the sum over levels l of 2^l times that
    // bit of kept_planes[l] and (where bit l of kept_words is set) of waiting[l]. Their index
    // sums and counts are taken from these words at the read-out, not a word at a time: about
    // 5 bit operations a word in place of 5 to 9 popcounts and their sums. (Only levels below
    // COUNTER_LEVELS are used: GLSL does not let a struct that is returned hold arrays sized by
    // a specialization constant.)
    uint kept_planes[MAX_COUNTER_LEVELS];
    uint waiting[MAX_COUNTER_LEVELS];
    int kept_words;
#endif
};

ColumnSums no_columns() {
    ColumnSums s;
    s.total = 0.0;
    s.occupied = 0.0;
#if BENT_NORMALS
    s.filled_uv = vec2(0.0);
    s.index_and_count = ivec2(0);
    s.end_moment = 0.0;
    [[unroll]] for (int level = 0; level < COUNTER_LEVELS; ++level) {
        s.kept_planes[level] = 0u;
        s.waiting[level] = 0u;
    }
    s.kept_words = 0;
#endif
    return s;
}

#if BENT_NORMALS
// Adds the index sum and count of `word`'s bits, of weight 2^level, to s.index_and_count.
void read_out(inout ColumnSums s, uint word, int level) {
    s.index_and_count.y += int(bitCount(word)) << level;
    s.index_and_count.x += field_index_sum(word, COUNTED_FIELD) << level;
}

// Adds the counted words' index sums and counts to s.index_and_count and empties the counter.
void flush_kept(inout ColumnSums s) {
    [[unroll]] for (int level = 0; level < COUNTER_LEVELS; ++level) {
        read_out(s, s.kept_planes[level], level);
        if (((s.kept_words >> level) & 1) == 1) {
            read_out(s, s.waiting[level], level);
        }
        s.kept_planes[level] = 0u;
    }
    s.kept_words = 0;
}

// Counts one word of kept bits in a binary counter of carry-save adders. The m-th word to
// reach a level (counting from 1) waits there when m is odd; when m is even a full adder of the
// level's plane, the waiting word and this one (5 operations) leaves the sum bits in the plane
// and carries to the next level. The word count is known when the shader is compiled (the
// loops are unrolled), so which level each word reaches is too: a word costs about one full
// adder, and the levels are read out when full and at the end (rippling each pair's carry
// through all the planes and reading out every 15 words costs fifteen times that at K = 8).
void add_kept(inout ColumnSums s, uint word) {
    int n = s.kept_words + 1;
    uint carry = word;
    bool placed = false;
    [[unroll]] for (int level = 0; level < COUNTER_LEVELS; ++level) {
        if (!placed) {
            if (((n >> level) & 1) == 1) {
                s.waiting[level] = carry;
                placed = true;
            } else {
                uint a = s.kept_planes[level] ^ s.waiting[level];
                uint next = (s.kept_planes[level] & s.waiting[level]) | (a & carry);
                s.kept_planes[level] = a ^ carry;
                carry = next;
            }
        }
    }
    s.kept_words = n;
    if (n == (1 << COUNTER_LEVELS) - 1) {
        flush_kept(s);
    }
}
#endif

// Adds to `s` the column (du, dv) from the sphere's centre (in voxels), whose slices from the
// windows' first one are `words`, the centre at cw along them. Returns, with a column's slices
// in one word, the slices its chord keeps (the caller counts them in batches), else 0.
uint add_column(uint words[WORDS], float du, float dv, float cw, inout ColumnSums s) {
    float h2 = RADIUS * RADIUS - du * du - dv * dv;
    uint kept = 0u;
    // (One return, at the end: SPIRV-Tools 2023.2 miscompiles early returns from inlined
    // functions in loops.)
    if (h2 > 0.0) {
        float half_chord = sqrt(h2);
        s.total += half_chord;
        float w0 = cw - half_chord, w1 = cw + half_chord;
        // w >= 0: truncation is floor, and w - floor(w) the fraction.
        float k0 = floor(w0), k1 = floor(w1);
        int r0 = int(k0), r1 = int(k1);
        float f0 = w0 - k0, f1 = w1 - k1;
        float b0, b1;
        int count;
        if (WORDS == 1) {
            uint bits = words[0];
            kept = bits & (0xffffffffu >> uint(31 - r1)) & (0xffffffffu << uint(r0));
            count = bitCount(kept);
            b0 = float((bits >> uint(r0)) & 1u);
            b1 = float((bits >> uint(r1)) & 1u);
        } else {
            count = count_bits(words, r0, r1);
            b0 = bit_at(words, r0);
            b1 = bit_at(words, r1);
        }
        // The end voxels count only their overlap with the chord: g0 and g1 are their parts
        // outside it, when filled.
        float g0 = f0 * b0, g1 = (1.0 - f1) * b1;
        float filled = float(count) - g0 - g1;
        s.occupied += filled;
#if BENT_NORMALS
        // Voxel k spans [k, k + 1]: its moment about cw is k + 0.5 - cw (the index sums and
        // counts are summed apart, the 0.5 - cw applied once per pixel). The end voxels lose
        // [k0, w0] and [w1, k1 + 1], whose moments are -(h + f0 / 2) g0 and (h + (1 - f1) / 2)
        // g1; they are taken at -(h + 1/2) g0 and (h + 1/2) g1, one product where the exact
        // form takes three. That is exact when an end voxel is whole (g = 1: it leaves the
        // chord with its moment, k + 0.5 - cw = -(h + 1/2) or h + 1/2) or not cut (g = 0), so
        // the sum stays continuous as a chord's end crosses a voxel's face, and is at most 1/8
        // voxel^2 off in between. (At the chord's ends, -h g0 and h g1, it jumped by half a
        // voxel^2 there: tests/bent_normals.rs, the camera path.)
        // The u moment is summed here, the v moment once a row. With the slices in one word
        // the index sums and counts are the caller's (add_kept).
        int index_total = COUNTED ? 0 : filled_index_sum(words, r0, r1);
        s.filled_uv.x += du * filled;
        s.index_and_count += COUNTED ? ivec2(0) : ivec2(index_total, count);
        s.end_moment += (half_chord + 0.5) * (g1 - g0);
#endif
    }
#if BENT_NORMALS
    return COUNTED ? kept : 0u;
#else
    return 0u;
#endif
}

// Whether any column of `brick` lies within R of c (its column centre nearest c does).
bool brick_reaches(ivec2 brick, ivec2 cell, vec2 c) {
    ivec2 first = brick * ivec2(BRICK_X, BRICK_Y);
    vec2 nearest = clamp(vec2(cell) + 0.5, vec2(first) + 0.5,
                         vec2(first + ivec2(BRICK_X, BRICK_Y)) - 0.5);
    vec2 dn = nearest - c;
    return dot(dn, dn) < RADIUS * RADIUS;
}

// Window layer `layer` of `brick` (0 outside the grid: below layer 0, past its last layer, or
// past its bricks), counted in `loads` when fetched.
uvec4 fetch_window(ivec2 brick, int layer, ivec3 size, inout uint loads) {
    bool in_grid = all(greaterThanEqual(brick, ivec2(0))) && all(lessThan(brick, size.xy));
    uvec4 texel = uvec4(0u);
    if (in_grid && layer >= 0 && layer < size.z) {
        // A cascade level's storage is toroidal, whole bricks wrapping.
        ivec2 stored = brick;
        if (CASCADE_LEVEL >= 0) {
            stored += cascade.level[CASCADE_LEVEL].wrap.xy;
            stored -= size.xy * ivec2(greaterThanEqual(stored, size.xy));
        }
        loads += 1u;
        texel = texelFetch(slicemap, (layer * size.y + stored.y) * size.x + stored.x);
    }
    return texel;
}

#if COSINE
#include "ao_cosine.glsl"
#endif

// The largest |i| of a column offset i from floor(c.u) that can lie within R of c on row
// offset j from floor(c.v), whatever c's fraction: |i| - 1/2 < sqrt(R^2 - (|j| - 1/2)^2).
int row_reach(int j) {
    float dv = max(float(abs(j)) - 0.5, 0.0);
    return int(ceil(sqrt(max(RADIUS * RADIUS - dv * dv, 0.0)) + 0.5)) - 1;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    ivec2 depth_size = textureSize(depth_image, 0);
    // The sample this pixel shades: itself, or the nearest of its 2x2 block at half resolution.
    ivec2 sp = px * SCALE;
    float depth = SCALE == 1 ? texelFetch(depth_image, sp, 0).r : 0.0;
    if (SCALE == 2) {
        // The block's four depths in one gather at their shared corner (the sampler clamps to
        // the edge, as the block past an odd size needs), in the order (0, 0), (1, 0), (0, 1),
        // (1, 1). Nearest is larger with reversed Z (far_depth 0), smaller without; the first
        // wins ties.
        vec4 g = textureGather(depth_image, vec2(px * 2 + 1) / vec2(depth_size));
        float block[4] = float[4](g.w, g.z, g.x, g.y);
        float sign_near = pc.far_depth == 0.0 ? 1.0 : -1.0;
        depth = block[0];
        [[unroll]] for (int k = 1; k < 4; ++k) {
            if (sign_near * (block[k] - depth) > 0.0) {
                depth = block[k];
                sp = min(px * 2 + ivec2(k & 1, k >> 1), depth_size - 1);
            }
        }
    }
    // The cleared depth: this pixel sees no geometry and does no AO work.
    if (depth == pc.far_depth) {
        out_ao = vec4(1.0, NO_SURFACE);
        if (CASCADE_LEVEL > 0) {
            out_ao = vec4(0.0); // level 0 wrote the 1
        }
#if BENT_NORMALS
        out_bent = vec4(0.0);
#endif
        return;
    }
    vec2 ndc = (vec2(sp) + 0.5) / vec2(depth_size) * 2.0 - 1.0;
    vec4 h = pc.voxel_from_ndc * vec4(ndc, depth, 1.0);
    vec3 p = h.xyz / h.w;
    vec3 n = normalize(pc.grid_from_normal * decode_normal(texelFetch(normal_image, sp, 0), ENCODING));
    const float R = RADIUS;
    vec3 c = p + (R + OFFSET) * n;
    // A NaN or zero normal, a depth that unprojects to infinity: nothing to sample.
    if (any(isnan(c)) || any(isinf(c))) {
        // (A NaN plane: the upsample never takes it.)
        out_ao = vec4(1.0, sample_plane(n, p));
        if (CASCADE_LEVEL > 0) {
            out_ao = vec4(0.0); // level 0 wrote the 1
        }
#if BENT_NORMALS
        out_bent = vec4(0.0);
#endif
        return;
    }

#if COUNT_LOADS
    if (CASCADE_LEVEL == 0) {
        atomicAdd(counter.totals[1], 1u);
    }
#endif
    // This level's share of the pixel, and (the last level) the share no level holds.
    float cascade_weight = 1.0;
    float cascade_rest = 0.0;
    // At half resolution every level writes the sample's plane through the point in level 0's
    // voxels, weighted like its AO, so that the levels' sum is the plane the upsample compares
    // against.
    vec3 cascade_p0 = p;
    if (CASCADE_LEVEL >= 0) {
        vec4 own = cascade.level[CASCADE_LEVEL].from_level0;
        vec3 p0 = (p - own.xyz) / own.w;
        cascade_p0 = p0;
        float outside = 1.0; // prod_{j < l} (1 - a_j)
        float a_own = 0.0;
        for (int j = 0; j <= CASCADE_LEVEL; ++j) {
            CascadeLevel lj = cascade.level[j];
            float scale = lj.from_level0.w / own.w; // this level's voxels to level j's
            vec3 pj = p0 * lj.from_level0.w + lj.from_level0.xyz;
            float rj = R * scale;
            // What the estimator reads: the sphere, or the cosine march's ball of 2R (and
            // its lift, under two voxels) about p.
            vec3 cj = COSINE == 1 ? pj : pj + (rj + float(lj.wrap.w) / 256.0) * n;
            float reach = COSINE == 1 ? 2.0 * rj + 2.0 : rj;
            float a = slicemap_ao_level_share(cj, reach, lj.extent_band, lj.wrap.z);
            if (j < CASCADE_LEVEL) {
                outside *= 1.0 - a;
            } else {
                a_own = a;
            }
        }
        cascade_weight = a_own * outside;
        cascade_rest = CASCADE_LEVEL == CASCADE_LEVELS - 1 ? (1.0 - a_own) * outside : 0.0;
        if (cascade_weight <= 0.0) {
            out_ao = vec4(cascade_rest, cascade_rest * sample_plane(n, p0));
#if BENT_NORMALS
            out_bent = vec4(cascade_rest * world_from_grid(n), 0.0);
#endif
            return;
        }
    }

    ivec3 size = ivec3(pc.bricks_u, pc.bricks_v, pc.layers);
    ivec2 columns = size.xy * ivec2(BRICK_X, BRICK_Y);
    uint loads = 0u;
#if COSINE
    vec3 bent_sum;
    int side = DIRECTION_PHASES == 16 ? 4 : 2;
    int phase = (px.x & (side - 1)) + side * (px.y & (side - 1));
    float ao = cosine_ao(p, n, phase, size, loads, bent_sum);
#else
    ColumnSums sums = no_columns();
#if BENT_NORMALS
    // The filled part's first moment about c, in voxels (u, v, w).
    vec3 filled_moment = vec3(0.0);
#endif
    // A sphere wholly outside the grid sees only empty space. (This also keeps the integer
    // conversions below within range for centres far from the grid.)
    bool outside = any(lessThan(c.xy + R, vec2(0.0))) || any(greaterThan(c.xy - R, vec2(columns)))
        || c.z + R < 0.0 || c.z - R > float(size.z * WINDOW_STRIDE + WINDOW_BITS);
    if (!outside) {
        // The windows' first slice, and the chord ends relative to it (>= 0, < 32 * WORDS).
        int layer0 = int(floor((c.z - R) / float(WINDOW_STRIDE)));
        // R <= cw < R + stride up to rounding; clamped so that every chord end lies in the
        // windows, 0 <= cw - h <= cw + h < 32 * WORDS, with no clamp per column.
        float cw = clamp(c.z - float(layer0 * WINDOW_STRIDE), R,
                         float(WINDOWS * WINDOW_BITS) - R - 1.0 / 64.0);
        ivec2 cell = ivec2(floor(c.xy));
        ivec2 brick0 = (cell - REACH) >> ivec2(findLSB(BRICK_X), findLSB(BRICK_Y));
        {
            // Every brick's windows first, then the columns row by row.
            uvec4 bricks[WINDOWS][BRICKS_V][BRICKS_U];
            [[unroll]] for (int by = 0; by < BRICKS_V; ++by) {
                [[unroll]] for (int bx = 0; bx < BRICKS_U; ++bx) {
                    ivec2 brick = brick0 + ivec2(bx, by);
                    bool reaches = brick_reaches(brick, cell, c.xy);
                    [[unroll]] for (int win = 0; win < WINDOWS; ++win) {
                        bricks[win][by][bx] = uvec4(0u);
                        // Layers beyond the sphere's top hold nothing it reaches.
                        if (reaches && float(win * WINDOW_BITS) <= cw + R) {
                            bricks[win][by][bx] = fetch_window(brick, layer0 + win * LAYER_STEP, size, loads);
                        }
                    }
                }
            }
            // Where column floor(c) - REACH sits in the first bricks.
            ivec2 align = cell - REACH - brick0 * ivec2(BRICK_X, BRICK_Y);
            int shift_bits = align.x * WINDOW_BITS;
            int word_shift = shift_bits >> 5;
            uint bit_shift = uint(shift_bits & 31);
            vec2 d0 = vec2(cell - REACH) + 0.5 - c.xy;
            [[unroll]] for (int j = 0; j < SPAN; ++j) {
                // Row floor(c.v) - REACH + j across the bricks (brick row (align.y + j) /
                // BRICK_Y, row (align.y + j) % BRICK_Y of it), each window's shifted so that
                // its column floor(c.u) - REACH comes first: word m takes the row's words
                // m + word_shift and the next.
                uint aligned[WINDOWS][SPAN_WORDS];
                [[unroll]] for (int win = 0; win < WINDOWS; ++win) {
                    [[unroll]] for (int m = 0; m < SPAN_WORDS; ++m) {
                        uint lo = 0u, hi = 0u;
                        [[unroll]] for (int t = 0; t < BRICK_Y; ++t) {
                            int by = (t + j) / BRICK_Y, r = (t + j) % BRICK_Y;
                            [[unroll]] for (int k = 0; k <= MAX_WORD_SHIFT; ++k) {
                                if (align.y == t && word_shift == k) {
                                    int q0 = min(m + k, ROW_WORDS - 1), q1 = min(m + k + 1, ROW_WORDS - 1);
                                    lo = bricks[win][by][q0 / BRICK_ROW_WORDS][r * BRICK_ROW_WORDS + q0 % BRICK_ROW_WORDS];
                                    hi = bricks[win][by][q1 / BRICK_ROW_WORDS][r * BRICK_ROW_WORDS + q1 % BRICK_ROW_WORDS];
                                }
                            }
                        }
                        aligned[win][m] = bit_shift == 0u ? lo : (lo >> bit_shift) | (hi << (32u - bit_shift));
                    }
                }
#if BENT_NORMALS
                // The row's kept bits gathered a word at a time (word `kept_word_index` of the
                // row, known at compile time) and counted as soon as the next column starts
                // another word: one live word, not the row's.
                uint kept_row_word = 0u;
                int kept_word_index = -1;
#endif
                float dv = d0.y + float(j);
#if BENT_NORMALS
                // The row's v moment is dv times its filled length: once a row.
                float occupied_before_row = sums.occupied;
#endif
                [[unroll]] for (int i = 0; i < SPAN; ++i) {
                    // Columns no sphere centre of this cell reaches (known at compile time).
                    if (abs(i - REACH) > row_reach(j - REACH)) {
                        continue;
                    }
                    // The column's slices from the pixel's first window on. (Filled in loops:
                    // SPIRV-Tools 2023.2's copy-propagate-arrays crashes on a lone store to
                    // this spec-constant-sized array.)
                    int bit = i * WINDOW_BITS;
                    uint words[WORDS];
                    [[unroll]] for (int q = 0; q < WORDS; ++q) {
                        words[q] = 0u;
                    }
                    [[unroll]] for (int win = 0; win < WINDOWS; ++win) {
                        uint window = (aligned[win][bit >> 5] >> uint(bit & 31)) & WINDOW_MASK;
                        int at = win * WINDOW_BITS;
                        words[at >> 5] |= window << uint(at & 31);
                    }
                    uint kept = add_column(words, d0.x + float(i), dv, cw, sums);
#if BENT_NORMALS
                    if (WINDOWS == 1) {
                        if (kept_word_index >= 0 && kept_word_index != bit >> 5) {
                            add_kept(sums, kept_row_word);
                            kept_row_word = 0u;
                        }
                        kept_word_index = bit >> 5;
                        kept_row_word |= kept << uint(bit & 31);
                    } else if (COUNTED) {
                        add_kept(sums, kept);
                    }
#endif
                }
#if BENT_NORMALS
                sums.filled_uv.y += dv * (sums.occupied - occupied_before_row);
                if (WINDOWS == 1 && kept_word_index >= 0) {
                    add_kept(sums, kept_row_word);
                }
#endif
            }
        }
        // The chords' lengths: twice the half chords summed above.
        sums.total *= 2.0;
#if BENT_NORMALS
        flush_kept(sums);
        float moment_w = float(sums.index_and_count.x)
            + (0.5 - cw) * float(sums.index_and_count.y) - sums.end_moment;
        filled_moment = vec3(sums.filled_uv, moment_w);
#endif
    } else {
        // Every column within R counts toward the sphere's volume; none is filled.
        sums.total = 1.0;
    }
    float ao = sums.total > 0.0 ? clamp(1.0 - sums.occupied / sums.total, 0.0, 1.0) : 1.0;
#endif
#if COUNT_LOADS
    {
        atomicAdd(counter.totals[0], loads);
        // A cascade's pixels are counted once, by level 0, and have no per-pixel record (the
        // levels' draws may not write one location in order).
        if (CASCADE_LEVEL < 0) {
            atomicAdd(counter.totals[1], 1u);
            int width = (depth_size.x + SCALE - 1) / SCALE;
            // (The cosine estimator: the point and 1 + its AO before the resolve.)
#if COSINE
            counter.per_pixel[px.y * width + px.x] = vec4(p, 1.0 + ao);
#else
            counter.per_pixel[px.y * width + px.x] = vec4(c, float(loads + 1u));
#endif
        }
    }
#endif
#if BENT_NORMALS
    {
#if COSINE
        // The cosine-weighted mean unblocked direction; the normal when none is unblocked.
        float b2 = dot(bent_sum, bent_sum);
        vec3 b = b2 > 0.0 ? bent_sum * inversesqrt(b2) : n;
#else
        // The empty length, in the moments' units (voxels: columns are one voxel apart).
        // (Outside the grid: total 1, nothing filled, so b = R n.)
        float empty = sums.total - sums.occupied;
        vec3 b = empty * R * n - filled_moment;
        float b2 = dot(b, b);
        // (Almost) nothing empty, or no direction: the normal.
        b = empty > 1.0e-4 * sums.total && b2 > 0.0 ? b * inversesqrt(b2) : n;
#endif
        out_bent = encode_bent(world_from_grid(b)); // (a permutation: still unit)
        if (CASCADE_LEVEL >= 0) {
            // Weighted like the AO; the share no level holds is the normal's. xyz only: a
            // vector blended across a band is renormalized by its reader.
            vec3 blended = cascade_weight * world_from_grid(b) + cascade_rest * world_from_grid(n);
            out_bent = vec4(blended, 0.0);
        }
    }
#endif
    if (ALBEDO >= 0.0 && WRITES_SAMPLES == 0) {
        ao = slicemap_ao_multi_bounce(ao, ALBEDO);
    }
    out_ao = vec4(ao, sample_plane(n, p));
    if (CASCADE_LEVEL >= 0) {
        out_ao = vec4(cascade_weight * ao + cascade_rest,
                      (cascade_weight + cascade_rest) * sample_plane(n, cascade_p0));
    }
}
