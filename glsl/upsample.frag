#version 460
#extension GL_GOOGLE_include_directive : require
// Half-resolution AO to full resolution, depth- and normal-aware (src/passes/upsample.rs).
//
// Each half-resolution sample holds (AO, its shaded point in voxels): the AO pass shaded the
// nearest sample of each 2x2 block. A full-resolution pixel takes the four half-resolution
// samples around it with bilinear weights, each times how close the sample's point lies to the
// pixel's own tangent plane (1 on the plane, 0 a voxel or more off it): across a silhouette the
// samples of the other surface are voxels off the plane and drop out, so AO does not bleed over
// depth edges. A pixel none of whose four samples lies on its plane takes the one of the four
// whose point is nearest its plane.

layout(set = 0, binding = 0) uniform sampler2D depth_image;
layout(set = 0, binding = 1) uniform sampler2D normal_image;
layout(set = 0, binding = 2) uniform sampler2D half_ao;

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

layout(location = 0) out float out_ao;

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

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(depth_image, px, 0).r;
    if (depth == pc.far_depth) {
        out_ao = 1.0;
        return;
    }
    vec2 ndc = (vec2(px) + 0.5) / vec2(textureSize(depth_image, 0)) * 2.0 - 1.0;
    vec4 h = pc.voxel_from_ndc * vec4(ndc, depth, 1.0);
    vec3 p = h.xyz / h.w;
    vec3 n = normalize(pc.grid_from_normal * decode_normal(texelFetch(normal_image, px, 0)));
    if (any(isnan(p)) || any(isinf(p)) || any(isnan(n))) {
        out_ao = 1.0;
        return;
    }
    ivec2 half_size = textureSize(half_ao, 0);
    // Block q covers full-resolution pixels 2q and 2q + 1: its centre is at 2q + 1.
    vec2 f = (vec2(px) + 0.5 - 1.0) * 0.5;
    ivec2 q0 = ivec2(floor(f));
    vec2 t = f - vec2(q0);
    float weight = 0.0;
    float occlusion = 0.0;
    float nearest = 1.0e30;
    float nearest_ao = 1.0;
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        ivec2 q = clamp(q0 + o, ivec2(0), half_size - 1);
        vec4 s = texelFetch(half_ao, q, 0);
        float off_plane = abs(dot(n, s.yzw - p));
        vec2 b = mix(1.0 - t, t, vec2(o));
        // NaN-safe: a sample with no finite point gets weight 0 and is never the nearest.
        float w = b.x * b.y * clamp(1.0 - off_plane / PLANE_TOLERANCE, 0.0, 1.0);
        w = w > 0.0 ? w : 0.0;
        weight += w;
        occlusion += w * (1.0 - s.x);
        if (off_plane < nearest) {
            nearest = off_plane;
            nearest_ao = s.x;
        }
    }
    // 1 - (weighted occlusion): exactly 1 where every sample is 1.
    float ao = weight > 1.0e-3 ? 1.0 - occlusion / weight : nearest_ao;
    out_ao = ALBEDO >= 0.0 ? multi_bounce(ao, ALBEDO) : ao;
}
