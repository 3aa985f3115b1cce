#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// The AO pass's samples to the output, depth-aware (src/passes/upsample.rs): half-resolution AO
// upsampled (SCALE 2), or the cosine estimator's full-resolution samples resolved (SCALE 1,
// resolve_main below).
// R16 (0 or 1, defined by build.rs): the output image's format, r8 or r16 (UNORM).
//
// Each half-resolution sample holds (AO, its tangent plane: n . p and octahedral n, in voxels):
// the AO pass shaded the nearest sample of each 2x2 block. A full-resolution pixel takes the
// four samples around it with bilinear weights, each times how close the pixel's point lies to
// the sample's plane (1 on it, 0 a voxel or more off it): across a silhouette the pixel's
// point lies voxels off the other surface's planes, whose samples drop out, so AO does not
// bleed over depth edges. A pixel off all four planes takes the sample whose plane is nearest.
//
// One invocation writes the 4x4 pixels 2q + 1 .. 2q + 4 (q = -1, 1, 3, ..), whose samples are
// q .. q + 2: nine samples (and their normals) read and decoded for sixteen pixels, and a pixel
// needs only its depth (a gather of four). A compute pass rather than a full-screen
// triangle: on lavapipe a full-screen fragment pass costs about 5 ms at 512 x 512 however
// little it does, a compute pass that writes as many pixels about 1.5 (docs/performance.md).

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0) uniform sampler2D depth_image;
layout(set = 0, binding = 1) uniform sampler2D half_ao;
#if R16
layout(set = 0, binding = 2, r16) uniform writeonly image2D target;
#else
layout(set = 0, binding = 2, r8) uniform writeonly image2D target;
#endif

layout(push_constant) uniform Push {
    mat4 voxel_from_ndc;   // (ndc.x, ndc.y, depth, 1) -> homogeneous (u, v, w) voxel coordinates
    mat3 grid_from_normal; // (unused here: the samples carry their planes)
    float far_depth;       // the depth of "no geometry": 0 with reversed Z, 1 without
} pc;

// Multi-bounce (see include/slicemap_ao_multi_bounce.glsl), applied to the upsampled AO: the albedo, or negative
// for none.
layout(constant_id = 0) const float ALBEDO = -1.0;
// 2: the samples are half resolution (upsample); 1: full resolution (resolve).
layout(constant_id = 1) const int SCALE = 2;
// 1: the samples march interleaved subsets of the cosine estimator's directions, which the
// upsample resolves (always so at SCALE 1).
layout(constant_id = 2) const int INTERLEAVED = 0;
// The resolve's reach, in the samples' voxels (R): a sample farther than this from the pixel's
// point does not weigh, nearer ones weigh by how near they are.
layout(constant_id = 3) const float RESOLVE_REACH = 4.0;

#include "slicemap_ao_multi_bounce.glsl"
#include "normals.glsl"

// Distance from a sample's tangent plane, in voxels, at which its weight reaches 0.
const float PLANE_TOLERANCE = 1.0;

// A pixel's weighted average of samples: the weights, the weighted occlusion, and the sample
// whose plane is nearest the pixel's point (the fallback when none weighs).
struct Blend {
    float weight;
    float occlusion;
    float nearest;
    float nearest_ao;
};

Blend blend_start() {
    return Blend(0.0, 0.0, 1.0e30, 1.0);
}

// Adds a sample of AO `ao` whose plane lies `off_plane` voxels from the pixel's point, at
// weight `base` times its plane weight (1 on the plane, 0 a voxel or more off it). A point at
// infinity, or a sample with a NaN plane (a NaN or zero normal): distances NaN or infinite,
// weight 0, never the nearest; a pixel with none reads 1.
float blend_weight(float base, float off_plane) {
    float w = base * clamp(1.0 - off_plane / PLANE_TOLERANCE, 0.0, 1.0);
    return w > 0.0 ? w : 0.0;
}

// Keeps the sample whose plane lies nearest (the fallback).
void blend_nearest(inout Blend r, float off_plane, float ao) {
    if (off_plane < r.nearest) {
        r.nearest = off_plane;
        r.nearest_ao = ao;
    }
}

void blend_add(inout Blend r, float base, float off_plane, float ao) {
    float w = blend_weight(base, off_plane);
    r.weight += w;
    r.occlusion += w * (1.0 - ao);
    blend_nearest(r, off_plane, ao);
}

// The blended AO, 1 - (weighted occlusion) (exactly 1 where every sample is 1), with
// multi-bounce; 1 where the pixel sees no geometry (the cleared depth).
float blend_end(Blend r, float depth, float far_depth) {
    float result = r.weight > 1.0e-3 ? 1.0 - r.occlusion / r.weight : r.nearest_ao;
    result = ALBEDO >= 0.0 ? slicemap_ao_multi_bounce(result, ALBEDO) : result;
    return depth == far_depth ? 1.0 : result;
}

// The AO of a full-resolution pixel of `depth` from the four samples (AO ao[k], plane n[k] . x
// = d[k]) at bilinear position `t` between them; h_xy = voxel_from_ndc * (ndc.x, ndc.y, 0, 1),
// to which the depth adds depth * voxel_from_depth.
float upsampled(float depth, vec4 h_xy, vec4 voxel_from_depth, vec4 ao, vec4 d, vec3 n[4],
                vec2 t, float far_depth) {
    vec4 h = h_xy + depth * voxel_from_depth;
    vec3 p = h.xyz * (1.0 / h.w);
    Blend r = blend_start();
    [[unroll]] for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        vec2 b = mix(1.0 - t, t, vec2(o));
        // Interleaved directions: the four samples are the four subsets, weighted alike.
        float bilinear = INTERLEAVED == 1 ? 0.25 : b.x * b.y;
        blend_add(r, bilinear, abs(dot(n[k], p) - d[k]), ao[k]);
    }
    return blend_end(r, depth, far_depth);
}

// Resolve: the cosine estimator's full-resolution pixels each march one of sixteen interleaved
// subsets of its directions (by their place in their 4x4 block, ao_cosine.glsl). A pixel takes
// the 5x5 samples around it, each weighted by how close the pixel's point lies to the sample's
// plane (as above), how far the sample's normal faces the pixel's, and how near the sample's
// point lies, 1 - distance / R; and along each axis by 1 2 2 + t 2 1, t one less the outer
// ring's mean distance weight.
// - Near, where the ring weighs in full, t = 0: 1 2 2 2 1 gives every subset the same weight,
//   so over a flat neighbourhood the resolve is the mean of all sixteen, the whole set, and a
//   surface point that moves across pixels (a moving camera) keeps its value.
// - Far away, and on surfaces seen edge-on, neighbouring pixels lie far apart on one plane: the
//   distance weight keeps the average from carrying a wall's dark foot up the wall or a
//   crease's occlusion over open ground, and the outer ring, two pixels out, drops first. What
//   is left is then a tent, 2 3 2, where 2 2 2 would be a box.
// (On `builtin:city2km`, cosine against ray-traced AO, with the inner 3x3 reaching 2R and the
// ring R, E from 60 up at 20 degrees: 0.352 with 1 2 2 2 1 everywhere, 0.335 with 1 2 3 2 1
// everywhere, 0.336 with this; street level 0.136, 0.137, 0.136; flicker walking the street
// 0.00159, 0.00233, 0.00161. One reach of R for all 25 reads 0.327 there and 0.136 at street
// level, and where pixels span 2R of road, 1.30 against 1.85. docs/cosine-estimator.md.)
// (At half resolution the upsample's four samples around a pixel are the 2x2 block's four
// subsets: it weighs them alike instead of bilinearly, a 2x2 box; measured 0.0205 mean MAE
// against ray-traced AO at 8 directions, where a 3x3 tent about the pixel's block gave 0.0188
// at four times the upsample's cost.)

// The sample at `at` of the sample image: past its edge, none (a NaN plane never weighs, nor
// is nearest).
void fetch_sample(ivec2 at, ivec2 samples_size, out float ao, out float d, out vec3 n) {
    bool inside = all(greaterThanEqual(at, ivec2(0))) && all(lessThan(at, samples_size));
    vec4 s = texelFetch(half_ao, clamp(at, ivec2(0), samples_size - 1), 0);
    ao = s.x;
    d = inside ? s.y : uintBitsToFloat(0x7fc00000u);
    n = normalize(octahedral_decode(s.zw));
}

// Full resolution: one invocation resolves the B x B pixels B r .. B r + B - 1 from the
// samples B r - 2 .. B r + B + 1 (B = RESOLVE_BLOCK, RESOLVE_BLOCK in src/passes/upsample.rs):
// (B + 4)^2 samples read, decoded and unprojected for B^2 pixels. On lavapipe, at 512 x 512,
// B = 2 resolves in 7.3 to 8.3 ms, 4 in 5.6 to 6.8, 8 in 4.8 to 5.4 (with the axis weights
// fixed; docs/performance-notes.md).
// At 8 an invocation holds 144 samples, more than a GPU keeps in registers: 4 is the middle
// (not measured on a GPU).
const int RESOLVE_BLOCK = 4;
const int RESOLVE_SPAN = RESOLVE_BLOCK + 4;
void resolve_main() {
    ivec2 size = imageSize(target);
    ivec2 first = RESOLVE_BLOCK * ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(first, size))) {
        return;
    }
    mat4 voxel_from_ndc = pc.voxel_from_ndc;
    float far_depth = pc.far_depth;
    // The samples and their pixels' depths and points (past the image: the edge pixel's,
    // which never weighs, the sample's plane being NaN).
    float ao[RESOLVE_SPAN][RESOLVE_SPAN], d[RESOLVE_SPAN][RESOLVE_SPAN];
    float depth[RESOLVE_SPAN][RESOLVE_SPAN];
    vec3 nn[RESOLVE_SPAN][RESOLVE_SPAN], pp[RESOLVE_SPAN][RESOLVE_SPAN];
    vec2 ndc_step = 2.0 / vec2(size);
    // The depths, four a gather (clamped to the edge as texelFetch clamps).
    [[unroll]] for (int j = 0; j < RESOLVE_SPAN; j += 2) {
        [[unroll]] for (int i = 0; i < RESOLVE_SPAN; i += 2) {
            vec4 g = textureGather(depth_image, vec2(first - 1 + ivec2(i, j)) / vec2(size));
            depth[j][i] = g.w;
            depth[j][i + 1] = g.z;
            depth[j + 1][i] = g.x;
            depth[j + 1][i + 1] = g.y;
        }
    }
    [[unroll]] for (int j = 0; j < RESOLVE_SPAN; ++j) {
        [[unroll]] for (int i = 0; i < RESOLVE_SPAN; ++i) {
            ivec2 at = first - 2 + ivec2(i, j);
            fetch_sample(at, size, ao[j][i], d[j][i], nn[j][i]);
            vec4 h = voxel_from_ndc * vec4((vec2(at) + 0.5) * ndc_step - 1.0, depth[j][i], 1.0);
            pp[j][i] = h.xyz * (1.0 / h.w);
        }
    }
    // Axis weights 1 2 2 + t 2 1, so a sample's weight is b_i b_j + t c_ij + t^2 [i = j = 2]
    // with b = 1 2 2 2 1 and c_ij = b_i [j = 2] + b_j [i = 2]: three sums, t known at the end.
    const float B[5] = float[5](1.0, 2.0, 2.0, 2.0, 1.0);
    [[unroll]] for (int a = 0; a < RESOLVE_BLOCK * RESOLVE_BLOCK; ++a) {
        ivec2 o = ivec2(a % RESOLVE_BLOCK, a / RESOLVE_BLOCK);
        ivec2 px = first + o;
        if (any(greaterThanEqual(px, size))) {
            continue;
        }
        // The pixel's own sample sits at 2 + o in the window.
        vec3 p = pp[2 + o.y][2 + o.x];
        vec3 n = nn[2 + o.y][2 + o.x];
        Blend r = blend_start();
        // (weight, weighted occlusion) over b_i b_j, c_ij and the own sample.
        vec2 box = vec2(0.0), cross = vec2(0.0), own = vec2(0.0);
        float ring = 0.0;
        [[unroll]] for (int j = 0; j < 5; ++j) {
            [[unroll]] for (int i = 0; i < 5; ++i) {
                ivec2 s = o + ivec2(i, j);
                vec3 ns = nn[s.y][s.x];
                bool outer = i == 0 || i == 4 || j == 0 || j == 4;
                float near = clamp(1.0 - distance(pp[s.y][s.x], p) / RESOLVE_REACH, 0.0, 1.0);
                // A sample past the image or without a plane holds nothing near (nor does a
                // NaN distance, between two points at infinity).
                ring += outer && near > 0.0 && !isnan(d[s.y][s.x]) ? near : 0.0;
                float off_plane = abs(dot(ns, p) - d[s.y][s.x]);
                float w = blend_weight(near * max(dot(ns, n), 0.0), off_plane);
                vec2 sample_sums = w * vec2(1.0, 1.0 - ao[s.y][s.x]);
                box += B[i] * B[j] * sample_sums;
                if (i == 2 || j == 2) {
                    cross += ((j == 2 ? B[i] : 0.0) + (i == 2 ? B[j] : 0.0)) * sample_sums;
                }
                if (i == 2 && j == 2) {
                    own = sample_sums;
                }
                blend_nearest(r, off_plane, ao[s.y][s.x]);
            }
        }
        // t: 0 where the outer ring's samples all lie near (every phase then weighs alike:
        // 1 2 2 2 1), 1 where none does (a tent, 1 2 3 2 1, over what is left).
        float t = 1.0 - ring / 16.0;
        vec2 sums = box + t * cross + t * t * own;
        r.weight = sums.x;
        r.occlusion = sums.y;
        imageStore(target, px, vec4(blend_end(r, depth[2 + o.y][2 + o.x], far_depth)));
    }
}

void main() {
    if (SCALE == 1) {
        resolve_main();
        return;
    }
    ivec2 size = imageSize(target);
    ivec2 half_size = textureSize(half_ao, 0);
    // This invocation's first sample: q = 2r - 1, its pixels 2q + 1 .. 2q + 4.
    ivec2 q = 2 * ivec2(gl_GlobalInvocationID.xy) - 1;
    if (any(greaterThanEqual(q, half_size))) {
        return;
    }
    // The invocation's push-constant reads happen once (each costs on lavapipe).
    mat4 voxel_from_ndc = pc.voxel_from_ndc;
    float far_depth = pc.far_depth;
    // Samples q .. q + 2 along each axis: [j][i] is q + (i, j).
    float ao[3][3], d[3][3];
    vec3 n[3][3];
    [[unroll]] for (int j = 0; j < 3; ++j) {
        [[unroll]] for (int i = 0; i < 3; ++i) {
            ivec2 at = clamp(q + ivec2(i, j), ivec2(0), half_size - 1);
            vec4 s = texelFetch(half_ao, at, 0);
            ao[j][i] = s.x;
            d[j][i] = s.y;
            n[j][i] = normalize(octahedral_decode(s.zw));
        }
    }
    vec2 ndc_step = 2.0 / vec2(size);
    vec2 ndc0 = (vec2(2 * q + 1) + 0.5) * ndc_step - 1.0;
    vec4 h_xy0 = voxel_from_ndc[0] * ndc0.x + voxel_from_ndc[1] * ndc0.y + voxel_from_ndc[3];
    vec4 step_x = voxel_from_ndc[0] * ndc_step.x, step_y = voxel_from_ndc[1] * ndc_step.y;
    // Four groups of 2x2 pixels: group g's pixels 2(q + g) + 1 + o sit at q + g + 0.25 + o / 2
    // among the samples (block q's centre is at 2q + 1), between samples q + g and q + g + 1.
    [[unroll]] for (int gy = 0; gy < 2; ++gy) {
        [[unroll]] for (int gx = 0; gx < 2; ++gx) {
            ivec2 first = 2 * (q + ivec2(gx, gy)) + 1;
            // The group's depths in one gather at their shared corner, in the order (0, 0),
            // (1, 0), (0, 1), (1, 1) (pixels past the image, clamped, are not written).
            vec4 g = textureGather(depth_image, vec2(first + 1) / vec2(size));
            float depths[4] = float[4](g.w, g.z, g.x, g.y);
            vec4 group_ao = vec4(ao[gy][gx], ao[gy][gx + 1], ao[gy + 1][gx], ao[gy + 1][gx + 1]);
            vec4 group_d = vec4(d[gy][gx], d[gy][gx + 1], d[gy + 1][gx], d[gy + 1][gx + 1]);
            vec3 group_n[4] = vec3[4](n[gy][gx], n[gy][gx + 1], n[gy + 1][gx], n[gy + 1][gx + 1]);
            [[unroll]] for (int a = 0; a < 4; ++a) {
                ivec2 o = ivec2(a & 1, a >> 1);
                ivec2 px = first + o;
                if (all(greaterThanEqual(px, ivec2(0))) && all(lessThan(px, size))) {
                    ivec2 from0 = px - (2 * q + 1);
                    vec4 h_xy = h_xy0 + float(from0.x) * step_x + float(from0.y) * step_y;
                    float value = upsampled(depths[a], h_xy, voxel_from_ndc[2], group_ao, group_d,
                                            group_n, vec2(0.25) + 0.5 * vec2(o), far_depth);
                    imageStore(target, px, vec4(value));
                }
            }
        }
    }
}
