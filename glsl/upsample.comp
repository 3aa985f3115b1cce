#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// Half-resolution AO to full resolution, depth- and normal-aware (src/passes/upsample.rs).
// R16 (0 or 1, defined by build.rs): the output image's format, r8 or r16 (UNORM).
//
// Each half-resolution sample holds (AO, its shaded point in voxels): the AO pass shaded the
// nearest sample of each 2x2 block. A full-resolution pixel takes the four half-resolution
// samples around it with bilinear weights, each times how close the sample's point lies to the
// pixel's own tangent plane (1 on the plane, 0 a voxel or more off it): across a silhouette the
// samples of the other surface are voxels off the plane and drop out, so AO does not bleed over
// depth edges. A pixel none of whose four samples lies on its plane takes the one of the four
// whose point is nearest its plane.
//
// One invocation writes the 2x2 pixels 2q + 1 .. 2q + 2 (q = -1 .. half size - 1), whose four
// samples are the same, q .. q + 1: a quarter of the invocations and of the sample fetches of
// a pass per pixel. A compute pass rather than a full-screen triangle: on lavapipe a
// full-screen fragment pass costs about 5 ms at 512 x 512 however little it does (README,
// "The AO pass's cost").

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0) uniform sampler2D depth_image;
layout(set = 0, binding = 1) uniform sampler2D normal_image;
layout(set = 0, binding = 2) uniform sampler2D half_ao;
#if R16
layout(set = 0, binding = 3, r16) uniform writeonly image2D target;
#else
layout(set = 0, binding = 3, r8) uniform writeonly image2D target;
#endif

layout(push_constant) uniform Push {
    mat4 voxel_from_ndc;   // (ndc.x, ndc.y, depth, 1) -> homogeneous (u, v, w) voxel coordinates
    mat3 grid_from_normal; // the normal image's space (world or view) -> (u, v, w) directions
    float far_depth;       // the depth of "no geometry": 0 with reversed Z, 1 without
} pc;

layout(constant_id = 0) const uint ENCODING = 0u;
// Multi-bounce (see multi_bounce.glsl), applied to the upsampled AO: the albedo, or negative
// for none.
layout(constant_id = 1) const float ALBEDO = -1.0;

#include "multi_bounce.glsl"

// Distance from the pixel's tangent plane, in voxels, at which a sample's weight reaches 0.
const float PLANE_TOLERANCE = 1.0;

vec3 decode_normal(vec4 t) {
    if (ENCODING == 1u) {
        return t.xyz * 2.0 - 1.0;
    }
    if (ENCODING == 2u) {
        vec3 n = vec3(t.xy, 1.0 - abs(t.x) - abs(t.y));
        float f = max(-n.z, 0.0);
        n.xy += vec2(n.x >= 0.0 ? -f : f, n.y >= 0.0 ? -f : f);
        return n;
    }
    return t.xyz;
}

// The AO of full-resolution pixel `px` from the four samples `s` (q + (k & 1, k >> 1)) at
// bilinear position `t` between them; `voxel_from_ndc` and `grid_from_normal` as in the push
// block (read once per invocation: each push-constant read costs on lavapipe).
float upsampled(ivec2 px, ivec2 size, vec4 s[4], vec2 t, mat4 voxel_from_ndc, mat3 grid_from_normal,
                float far_depth) {
    float depth = texelFetch(depth_image, px, 0).r;
    vec2 ndc = (vec2(px) + 0.5) / vec2(size) * 2.0 - 1.0;
    vec4 h = voxel_from_ndc * vec4(ndc, depth, 1.0);
    vec3 p = h.xyz / h.w;
    vec3 n = normalize(grid_from_normal * decode_normal(texelFetch(normal_image, px, 0)));
    float ao = 1.0;
    // The cleared depth, a NaN or zero normal, a point at infinity: 1.
    if (depth != far_depth && !any(isnan(p)) && !any(isinf(p)) && !any(isnan(n))) {
        float weight = 0.0;
        float occlusion = 0.0;
        float nearest = 1.0e30;
        float nearest_ao = 1.0;
        [[unroll]] for (int k = 0; k < 4; ++k) {
            ivec2 o = ivec2(k & 1, k >> 1);
            float off_plane = abs(dot(n, s[k].yzw - p));
            vec2 b = mix(1.0 - t, t, vec2(o));
            // NaN-safe: a sample with no finite point gets weight 0 and is never the nearest.
            float w = b.x * b.y * clamp(1.0 - off_plane / PLANE_TOLERANCE, 0.0, 1.0);
            w = w > 0.0 ? w : 0.0;
            weight += w;
            occlusion += w * (1.0 - s[k].x);
            if (off_plane < nearest) {
                nearest = off_plane;
                nearest_ao = s[k].x;
            }
        }
        // 1 - (weighted occlusion): exactly 1 where every sample is 1.
        ao = weight > 1.0e-3 ? 1.0 - occlusion / weight : nearest_ao;
        ao = ALBEDO >= 0.0 ? multi_bounce(ao, ALBEDO) : ao;
    }
    return ao;
}

void main() {
    ivec2 size = imageSize(target);
    ivec2 half_size = textureSize(half_ao, 0);
    ivec2 q = ivec2(gl_GlobalInvocationID.xy) - 1;
    if (any(greaterThanEqual(q, half_size))) {
        return;
    }
    mat4 voxel_from_ndc = pc.voxel_from_ndc;
    mat3 grid_from_normal = pc.grid_from_normal;
    float far_depth = pc.far_depth;
    vec4 s[4];
    [[unroll]] for (int k = 0; k < 4; ++k) {
        s[k] = texelFetch(half_ao, clamp(q + ivec2(k & 1, k >> 1), ivec2(0), half_size - 1), 0);
    }
    // Pixel 2q + 1 + a sits at f = (px + 0.5 - 1) / 2 = q + 0.25 + a / 2 among the samples
    // (block q's centre is at 2q + 1).
    [[unroll]] for (int a = 0; a < 4; ++a) {
        ivec2 o = ivec2(a & 1, a >> 1);
        ivec2 px = 2 * q + 1 + o;
        if (all(greaterThanEqual(px, ivec2(0))) && all(lessThan(px, size))) {
            float ao = upsampled(px, size, s, vec2(0.25) + 0.5 * vec2(o), voxel_from_ndc,
                                 grid_from_normal, far_depth);
            imageStore(target, px, vec4(ao));
        }
    }
}
