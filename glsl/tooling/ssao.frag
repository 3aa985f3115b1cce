#version 460
// Screen-space AO with a normal-oriented hemisphere kernel (Crytek's SSAO as turned to the
// normal by later engines): SAMPLES points in the hemisphere of radius r above the shaded point,
// each counted as occluded when the depth buffer shows a surface in front of it, weighted by a
// range check that ignores surfaces much nearer than the shaded point (the halo fix).
#extension GL_GOOGLE_include_directive : require
#include "screen_space.glsl"

layout(constant_id = 0) const int SAMPLES = 16;

// Van der Corput radical inverse: kernel lengths decorrelated from the directions.
float radical_inverse(uint i) {
    return float(bitfieldReverse(i) >> 8u) * (1.0 / 16777216.0);
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(depth_image, px, 0).r;
    if (depth <= 0.0) {
        out_ao = 1.0;
        return;
    }
    vec3 p = view_position(vec2(px) + 0.5, depth);
    vec3 n = view_normal(px);
    float radius = pc.projection.w;
    // Tangent frame turned by a per-pixel angle.
    vec3 helper = abs(n.z) < 0.9 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0);
    vec3 t0 = normalize(cross(helper, n));
    vec3 b0 = cross(n, t0);
    float a = 2.0 * PI * noise(px, 0u);
    vec3 t = cos(a) * t0 + sin(a) * b0;
    vec3 b = cross(n, t);
    float bias = 0.02 * radius;
    float occlusion = 0.0;
    for (int i = 0; i < SAMPLES; ++i) {
        // Fibonacci directions over the hemisphere (uniform in cos theta), lengths from 0.1 r
        // to r, denser near the point (the usual lerp(0.1, 1, s^2)).
        float u = (float(i) + 0.5) / float(SAMPLES);
        float cos_theta = 1.0 - u;
        float sin_theta = sqrt(max(0.0, 1.0 - cos_theta * cos_theta));
        float phi = float(i) * 2.39996323;
        vec3 d = t * (sin_theta * cos(phi)) + b * (sin_theta * sin(phi)) + n * cos_theta;
        float s = radical_inverse(uint(i) + 1u);
        vec3 q = p + d * radius * mix(0.1, 1.0, s * s);
        float scene_depth = depth_at(pixel_of(q));
        if (scene_depth <= 0.0) {
            continue; // Sky: nothing in front of the sample.
        }
        float scene_distance = view_distance(scene_depth);
        float sample_distance = -q.z;
        float range = smoothstep(0.0, 1.0, radius / abs(-p.z - scene_distance));
        occlusion += scene_distance < sample_distance - bias ? range : 0.0;
    }
    out_ao = clamp(1.0 - occlusion / float(SAMPLES), 0.0, 1.0);
}
