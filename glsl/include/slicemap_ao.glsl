// slicemap-ao's occlusion queries for a host's own shaders (forward, transparent, particles,
// volumes). Include it after defining the descriptor set index it binds to:
//
//     #define SLICEMAP_AO_SET 2
//     #include "slicemap_ao.glsl"
//
// and bind the module's query set there (AoModule::query_bindings; docs/queries.md). It reads
// the latest repacked slicemap of every cascade level and gives, at a world-space point:
//
//   float slicemap_ao(vec3 world_pos, vec3 world_normal)
//       The AO pass's value at a surface point with that (unit or not) normal: the module's
//       estimator (tangent sphere or cosine), its cascade level choice and blending, and its
//       multi-bounce fit when the module applies one.
//   float slicemap_ao_directions(vec3 world_pos, vec3 world_normal, int phase, int phases)
//       The same over the cosine estimator's direction slots k with k % phases == phase (slot
//       k: the (k / P)-th direction that the AO pass's pixels of phase k % P march; phases 1
//       to 16): the AO pass's full-resolution pixels march phase (x & 3) + 4 (y & 3) of 16 and
//       its resolve averages 5x5 pixels (at half resolution, (x & 1) + 2 (y & 1) of 4 over
//       2x2); a host may march one of 4 phases for a quarter of the cost. The sphere estimator
//       ignores phase and phases.
//   float slicemap_ao_point(vec3 world_pos)
//       For points with no surface (particles, fog, hair): the sphere estimator's empty
//       fraction of the ball of radius R about the point; the cosine estimator's share of a
//       uniform set of directions over the whole sphere that see 2R of empty space from it.
//       1 in free space, 0 deep inside a solid. No multi-bounce.
//   vec3 slicemap_bent_normal(vec3 world_pos, vec3 world_normal)
//       The estimator's bent normal (unit, world space), as the AO pass writes it when the
//       module has bent normals (the query needs no bent-normal option).
//   float slicemap_ao_bent(vec3 world_pos, vec3 world_normal, out vec3 bent_normal)
//       Both of the above from one walk over the voxels.
//
// Points outside every level's window read as unoccluded (1; the normal as bent normal). The
// loops take their bounds from the module's uniform block, which the module checked and
// clamps again here.

#ifndef SLICEMAP_AO_SET
#define SLICEMAP_AO_SET 0
#endif

#include "slicemap_ao_cascade.glsl"
#include "slicemap_ao_directions.glsl"
#include "slicemap_ao_multi_bounce.glsl"

// One cascade level (a single grid is one level whose window holds the scene).
struct SlicemapAoLevel {
    vec4 from_level0; // p_j = p_0 * w + xyz: this level's voxels from level 0's
    vec4 extent_band; // the window's voxels along u, v, w; the blend band, in its voxels
    ivec4 wrap;       // xy: storage brick of the window's first brick; z: the window's sides
                      // past the scene's bounds (slicemap_ao_level_share); w: the sphere's
                      // lift beyond R there, in 1/256 of its voxels
    ivec4 size;       // bricks along u, v; window layers; the cosine march's steps
};

layout(std140, set = SLICEMAP_AO_SET, binding = 0) uniform SlicemapAoQuery {
    mat4 voxel_from_world;  // world points to level 0's window voxels (u, v, w)
    mat4 grid_from_world;   // world directions to (u, v, w) (a permutation; xyz only)
    ivec4 brick;            // brick columns along u, v; window bits; window stride
    ivec4 config;           // levels; cosine directions a pixel (0: the sphere); phases; w axis
    vec4 shading;           // R in level 0's voxels; unused; albedo (< 0: none);
                            // 1 when the AO pass blends the levels before the multi-bounce fit
    SlicemapAoLevel level[6];
} slicemap_ao_query;

layout(set = SLICEMAP_AO_SET, binding = 1) uniform usamplerBuffer slicemap_ao_level0;
layout(set = SLICEMAP_AO_SET, binding = 2) uniform usamplerBuffer slicemap_ao_level1;
layout(set = SLICEMAP_AO_SET, binding = 3) uniform usamplerBuffer slicemap_ao_level2;
layout(set = SLICEMAP_AO_SET, binding = 4) uniform usamplerBuffer slicemap_ao_level3;
layout(set = SLICEMAP_AO_SET, binding = 5) uniform usamplerBuffer slicemap_ao_level4;
layout(set = SLICEMAP_AO_SET, binding = 6) uniform usamplerBuffer slicemap_ao_level5;

// Bounds on what the uniform block may ask for: R of 64 voxels, 1,024 directions.
const int SLICEMAP_AO_MAX_REACH = 64;
const int SLICEMAP_AO_MAX_DIRECTIONS = 1024;

// Texel i of level l's repacked slicemap.
uvec4 slicemap_ao_texel(int l, int i) {
    if (l == 0) return texelFetch(slicemap_ao_level0, i);
    if (l == 1) return texelFetch(slicemap_ao_level1, i);
    if (l == 2) return texelFetch(slicemap_ao_level2, i);
    if (l == 3) return texelFetch(slicemap_ao_level3, i);
    if (l == 4) return texelFetch(slicemap_ao_level4, i);
    return texelFetch(slicemap_ao_level5, i);
}

// A level's storage, read once from the uniform block, and the brick texel read last.
struct SlicemapAoReader {
    int level;
    ivec3 size;   // bricks along u, v; window layers
    ivec2 wrap;   // storage brick of the window's first brick
    ivec2 brick;  // a brick's columns along u, v
    int bits;     // a window's slices
    int stride;   // slices from one window layer to the next
    ivec2 brick_log; // log2 of brick (every layout's sizes are powers of two)
    int stride_log;
    int key;
    uvec4 texel;
};

SlicemapAoReader slicemap_ao_reader(int level) {
    SlicemapAoReader r;
    r.level = level;
    r.size = slicemap_ao_query.level[level].size.xyz;
    r.wrap = slicemap_ao_query.level[level].wrap.xy;
    r.brick = slicemap_ao_query.brick.xy;
    r.bits = slicemap_ao_query.brick.z;
    r.stride = slicemap_ao_query.brick.w;
    r.brick_log = findLSB(r.brick);
    r.stride_log = findLSB(r.stride);
    r.key = -1;
    r.texel = uvec4(0u);
    return r;
}

// Column `col`'s slices in window layer `layer`: bit k is slice layer * stride + k (0 outside
// the grid, as the AO pass reads it).
uint slicemap_ao_column(inout SlicemapAoReader r, ivec2 col, int layer) {
    if (any(lessThan(col, ivec2(0))) || layer < 0 || layer >= r.size.z) {
        return 0u;
    }
    ivec2 brick = col >> r.brick_log;
    if (any(greaterThanEqual(brick, r.size.xy))) {
        return 0u;
    }
    // Cascade levels are stored toroidally, whole bricks wrapping.
    ivec2 stored = brick + r.wrap;
    stored -= r.size.xy * ivec2(greaterThanEqual(stored, r.size.xy));
    int key = (layer * r.size.y + stored.y) * r.size.x + stored.x;
    if (key != r.key) {
        r.key = key;
        r.texel = slicemap_ao_texel(r.level, key);
    }
    ivec2 within = col - brick * r.brick;
    int bit = (within.y * r.brick.x + within.x) * r.bits;
    uint word = r.texel[bit >> 5] >> uint(bit & 31);
    return r.bits >= 32 ? word : word & ((1u << uint(r.bits)) - 1u);
}

// Whether voxel v is filled, read from window layer `layer` (which holds v.z).
bool slicemap_ao_filled(inout SlicemapAoReader r, ivec3 v, int layer) {
    uint column = slicemap_ao_column(r, v.xy, layer);
    int k = v.z - (layer << r.stride_log);
    return k >= 0 && k < 32 && ((column >> uint(k)) & 1u) != 0u;
}

// The sum of the indices of `word`'s set bits: bit p of each index, counted per bit plane.
int slicemap_ao_index_sum(uint word) {
    return bitCount(word & 0xaaaaaaaau) + 2 * bitCount(word & 0xccccccccu)
        + 4 * bitCount(word & 0xf0f0f0f0u) + 8 * bitCount(word & 0xff00ff00u)
        + 16 * bitCount(word & 0xffff0000u);
}

// The sphere estimator on `level`: the empty fraction of the ball of `radius` voxels about c
// (level voxels), as the AO pass sums it: columns within R of c are points carrying their
// chord, [c.w - h, c.w + h] with h^2 = R^2 - d^2; a filled voxel adds its overlap with the
// chord. `moment`: the filled part's first moment about c, the end voxels' parts outside the
// chords taken at -(h + 1/2) and (h + 1/2) as the AO pass takes them.
// `empty` and `total`: the empty and whole chord lengths summed (1 and 1 outside the grid).
float slicemap_ao_sphere(int level, vec3 c, float radius, out vec3 moment, out float empty,
                         out float total) {
    moment = vec3(0.0);
    empty = 1.0;
    total = 1.0;
    SlicemapAoLevel lv = slicemap_ao_query.level[level];
    int stride = slicemap_ao_query.brick.w, bits = slicemap_ao_query.brick.z;
    ivec2 columns = lv.size.xy * slicemap_ao_query.brick.xy;
    float R = radius;
    if (any(lessThan(c.xy + R, vec2(0.0))) || any(greaterThan(c.xy - R, vec2(columns)))
        || c.z + R < 0.0 || c.z - R > float(lv.size.z * stride + bits)) {
        return 1.0;
    }
    // The AO pass's windows: the first slice, the centre along them (clamped as it clamps).
    int windows = max(int(ceil((float(stride) + 2.0 * R) / float(bits))), 1);
    int layer0 = int(floor((c.z - R) / float(stride)));
    float cw = clamp(c.z - float(layer0 * stride), R, float(windows * bits) - R - 1.0 / 64.0);
    int layer_step = bits / stride;
    int bits_log = findLSB(bits);
    int reach = min(int(ceil(R + 0.5)) - 1, SLICEMAP_AO_MAX_REACH);
    ivec2 cell = ivec2(floor(c.xy));
    SlicemapAoReader reader = slicemap_ao_reader(level);
    float occupied = 0.0;
    total = 0.0;
    for (int j = -reach; j <= reach; ++j) {
        float dv = float(cell.y + j) + 0.5 - c.y;
        for (int i = -reach; i <= reach; ++i) {
            float du = float(cell.x + i) + 0.5 - c.x;
            float h2 = R * R - du * du - dv * dv;
            if (h2 <= 0.0) {
                continue;
            }
            float h = sqrt(h2);
            total += h;
            float w0 = cw - h, w1 = cw + h;
            float k0 = floor(w0), k1 = floor(w1);
            int r0 = int(k0), r1 = int(k1);
            ivec2 col = cell + ivec2(i, j);
            int count = 0, index_sum = 0;
            bool b0 = false, b1 = false;
            // Slices r0 .. r1 from the windows the AO pass reads them from: the w-th holds
            // slices w * bits .. (w + 1) * bits - 1 (from the first window's first).
            for (int w = r0 >> bits_log; w <= r1 >> bits_log; ++w) {
                uint column = slicemap_ao_column(reader, col, layer0 + w * layer_step);
                int lo = max(r0 - w * bits, 0), hi = min(r1 - w * bits, bits - 1);
                uint below_hi = hi >= 31 ? 0xffffffffu : (1u << uint(hi + 1)) - 1u;
                uint kept = column & below_hi & ~((1u << uint(lo)) - 1u);
                int n = bitCount(kept);
                count += n;
                index_sum += slicemap_ao_index_sum(kept) + w * bits * n;
                b0 = b0 || (r0 >= w * bits && ((column >> uint(r0 - w * bits)) & 1u) != 0u);
                b1 = b1 || (r1 < (w + 1) * bits && ((column >> uint(r1 - w * bits)) & 1u) != 0u);
            }
            float g0 = (w0 - k0) * float(b0), g1 = (1.0 - (w1 - k1)) * float(b1);
            float filled = float(count) - g0 - g1;
            occupied += filled;
            moment.x += du * filled;
            moment.y += dv * filled;
            moment.z += float(index_sum) + (0.5 - cw) * float(count) - (h + 0.5) * (g1 - g0);
        }
    }
    total *= 2.0;
    empty = total - occupied;
    return total > 0.0 ? clamp(1.0 - occupied / total, 0.0, 1.0) : 1.0;
}

// The cosine estimator on `level` at p (level voxels) with unit n (grid axes): the share of
// the AO pass's directions in slots k = phase, phase + phases, ... that reach 2R unblocked, and
// their sum (slot k: the (k / P)-th direction of the pass's phase k % P, of P). `point`: from
// p itself over a uniform set on the whole sphere (no normal).
float slicemap_ao_cosine(int level, vec3 p, vec3 n, float radius, int phase, int phases,
                         bool point, out vec3 bent) {
    SlicemapAoLevel lv = slicemap_ao_query.level[level];
    int stride = slicemap_ao_query.brick.w;
    int layer_step = slicemap_ao_query.brick.z / stride;
    int count = clamp(slicemap_ao_query.config.y * slicemap_ao_query.config.z, 1,
                      SLICEMAP_AO_MAX_DIRECTIONS);
    int steps = clamp(lv.size.w, 1, 2 * SLICEMAP_AO_MAX_REACH);
    float step_length = 2.0 * radius / float(steps);
    vec3 t, b;
    slicemap_ao_tangent_frame(n, t, b);
    vec3 o = point ? p : p + slicemap_ao_cosine_lift(n) * n;
    bent = vec3(0.0);
    ivec2 columns = lv.size.xy * slicemap_ao_query.brick.xy;
    int slices = lv.size.z * stride;
    float ball = 2.0 * radius + 1.0;
    if (any(lessThan(o + ball, vec3(0.0))) || any(greaterThan(o - ball, vec3(columns, slices)))) {
        bent = n;
        return 1.0;
    }
    phases = clamp(phases, 1, 16);
    // The set's own runs (the AO pass's phases); the caller's phase picks slots k of them.
    int runs = clamp(slicemap_ao_query.config.z, 1, 16);
    int visible = 0, marched = 0;
    SlicemapAoReader reader = slicemap_ao_reader(level);
    for (int k = clamp(phase, 0, phases - 1); k < count; k += phases) {
        vec3 d;
        if (point) {
            // A spherical Fibonacci set over the whole sphere.
            float z = 1.0 - (2.0 * float(k) + 1.0) / float(count);
            float r = sqrt(max(1.0 - z * z, 0.0));
            float phi = 2.39996322972865332 * float(k);
            d = vec3(r * cos(phi), r * sin(phi), z);
        } else {
            int index = slicemap_ao_cosine_index(k / runs, k % runs, runs);
            d = slicemap_ao_cosine_direction(index, count, t, b, n);
        }
        // Descending along w with overlapping windows: each slice from the layer below, as
        // the AO pass reads it.
        int layer_back = d.z < 0.0 ? layer_step - 1 : 0;
        vec3 step = d * step_length;
        vec3 q = o;
        bool blocked = false;
        for (int s = 0; s < steps; ++s) {
            q += step;
            ivec3 v = ivec3(floor(q));
            int layer = v.z < 0 ? -1 : max((v.z >> reader.stride_log) - layer_back, 0);
            blocked = slicemap_ao_filled(reader, v, layer)
                && (point || slicemap_ao_cosine_blocks(v, p, n));
            if (blocked) {
                break;
            }
        }
        marched += 1;
        if (!blocked) {
            visible += 1;
            bent += d;
        }
    }
    return float(visible) / float(max(marched, 1));
}

// Grid (u, v, w) directions to world (x, y, z).
vec3 slicemap_ao_world_from_grid(vec3 g) {
    uint w = uint(slicemap_ao_query.config.w);
    vec3 world;
    world[(w + 1u) % 3u] = g.x;
    world[(w + 2u) % 3u] = g.y;
    world[w % 3u] = g.z;
    return world;
}

// 0: a surface point (normal n); 1: a point with no normal.
const int SLICEMAP_AO_SURFACE = 0;
const int SLICEMAP_AO_POINT = 1;

// The blended estimate over the levels, as the AO pass's draws add it: level l's share is
// a_l prod_{j < l} (1 - a_j), a_j rising from 0 at level j's window border (less what the
// estimator reads) to 1 a band further in; the share no level holds is unoccluded.
// `bent`: the blended bent normal (world space, unit).
float slicemap_ao_blend(vec3 world_pos, vec3 world_normal, int mode, int phase, int phases,
                        out vec3 bent) {
    vec3 p0 = (slicemap_ao_query.voxel_from_world * vec4(world_pos, 1.0)).xyz;
    vec3 n = mode == SLICEMAP_AO_POINT ? vec3(0.0, 0.0, 1.0)
        : normalize(mat3(slicemap_ao_query.grid_from_world) * world_normal);
    bool cosine = slicemap_ao_query.config.y > 0;
    bool bounce = slicemap_ao_query.shading.z >= 0.0 && mode == SLICEMAP_AO_SURFACE;
    bool bounce_after = slicemap_ao_query.shading.w > 0.0;
    float R0 = slicemap_ao_query.shading.x;
    int levels = clamp(slicemap_ao_query.config.x, 1, 6);
    float ao = 0.0, outside = 1.0;
    vec3 bent_sum = vec3(0.0);
    if (any(isnan(p0)) || any(isinf(p0)) || any(isnan(n))) {
        bent = world_normal;
        return 1.0;
    }
    for (int l = 0; l < levels && outside > 0.0; ++l) {
        SlicemapAoLevel lv = slicemap_ao_query.level[l];
        vec3 p = p0 * lv.from_level0.w + lv.from_level0.xyz;
        float R = R0 * lv.from_level0.w, lift = float(lv.wrap.w) / 256.0;
        // What the estimator reads: the lifted sphere, the ball of R, or the cosine march's
        // ball of 2R (and its lift, under two voxels).
        vec3 c = cosine || mode == SLICEMAP_AO_POINT ? p : p + (R + lift) * n;
        float reach = cosine ? 2.0 * R + 2.0 : R;
        float a = slicemap_ao_level_share(c, reach, lv.extent_band, lv.wrap.z);
        float weight = a * outside;
        outside *= 1.0 - a;
        if (weight <= 0.0) {
            continue;
        }
        float level_ao;
        vec3 b;
        if (cosine) {
            level_ao = slicemap_ao_cosine(l, p, n, R, phase, phases, mode == SLICEMAP_AO_POINT, b);
            float b2 = dot(b, b);
            b = b2 > 0.0 ? b * inversesqrt(b2) : n;
        } else {
            vec3 moment;
            float empty, total;
            level_ao = slicemap_ao_sphere(l, c, R, moment, empty, total);
            b = empty * R * n - moment;
            float b2 = dot(b, b);
            b = empty > 1.0e-4 * total && b2 > 0.0 ? b * inversesqrt(b2) : n;
        }
        if (bounce && !bounce_after) {
            level_ao = slicemap_ao_multi_bounce(level_ao, slicemap_ao_query.shading.z);
        }
        ao += weight * level_ao;
        bent_sum += weight * slicemap_ao_world_from_grid(b);
    }
    ao += outside;
    bent_sum += outside * slicemap_ao_world_from_grid(n);
    if (bounce && bounce_after) {
        ao = slicemap_ao_multi_bounce(ao, slicemap_ao_query.shading.z);
    }
    float b2 = dot(bent_sum, bent_sum);
    bent = b2 > 0.0 ? bent_sum * inversesqrt(b2) : world_normal;
    return ao;
}

float slicemap_ao_directions(vec3 world_pos, vec3 world_normal, int phase, int phases) {
    vec3 bent;
    return slicemap_ao_blend(world_pos, world_normal, SLICEMAP_AO_SURFACE, phase, phases, bent);
}

float slicemap_ao(vec3 world_pos, vec3 world_normal) {
    return slicemap_ao_directions(world_pos, world_normal, 0, 1);
}

float slicemap_ao_point(vec3 world_pos) {
    vec3 bent;
    return slicemap_ao_blend(world_pos, vec3(0.0), SLICEMAP_AO_POINT, 0, 1, bent);
}

float slicemap_ao_bent(vec3 world_pos, vec3 world_normal, out vec3 bent_normal) {
    return slicemap_ao_blend(world_pos, world_normal, SLICEMAP_AO_SURFACE, 0, 1, bent_normal);
}

vec3 slicemap_bent_normal(vec3 world_pos, vec3 world_normal) {
    vec3 bent;
    slicemap_ao_blend(world_pos, world_normal, SLICEMAP_AO_SURFACE, 0, 1, bent);
    return bent;
}
