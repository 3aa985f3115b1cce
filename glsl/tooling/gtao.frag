#version 460
// Ground-truth AO (Jimenez et al. 2016) as Intel's XeGTAO ships it (XeGTAO_MainPass): per
// pixel, SLICES screen-space directions; along each, STEPS depth samples per side find the
// highest horizon within the effect radius (with XeGTAO's distance falloff); the visible arc
// between the two horizons is integrated in closed form against the normal projected into the
// slice (cosine-weighted visibility). Uses full-resolution depth (no depth MIP chain), no
// thin-occluder heuristic, final power 1 (the ground-truth setting) and no denoiser.
#extension GL_GOOGLE_include_directive : require
#include "screen_space.glsl"

layout(constant_id = 0) const int SLICES = 2;
layout(constant_id = 1) const int STEPS = 4;

const float FALLOFF_RANGE = 0.615; // XeGTAO's default, as a fraction of the radius
const float PIXEL_TOO_CLOSE = 1.3; // pixels: the first step skips the centre pixel

float fast_acos(float x) {
    return acos(clamp(x, -1.0, 1.0));
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(depth_image, px, 0).r;
    if (depth <= 0.0) {
        out_ao = 1.0;
        return;
    }
    vec2 centre = vec2(px) + 0.5;
    vec3 p = view_position(centre, depth);
    vec3 normal = view_normal(px);
    vec3 view = toward_camera(p);
    float radius = pc.projection.w;
    float falloff_range = FALLOFF_RANGE * radius;
    float falloff_from = radius - falloff_range;
    float falloff_mul = -1.0 / falloff_range;
    float falloff_add = falloff_from / falloff_range + 1.0;
    // Pixels per world unit at this depth: the radius on screen.
    float screen_radius = radius * pixels_per_unit(p);
    float min_s = PIXEL_TOO_CLOSE / screen_radius;
    float slice_noise = noise(px, 0u);
    float step_noise = noise(px, 1u);

    float visibility = 0.0;
    for (int slice = 0; slice < SLICES; ++slice) {
        float phi = (float(slice) + slice_noise) / float(SLICES) * PI;
        // Image y grows downward, view y upward.
        vec2 omega = vec2(cos(phi), -sin(phi)) * screen_radius;
        vec3 direction = vec3(cos(phi), sin(phi), 0.0);
        vec3 ortho = direction - dot(direction, view) * view;
        vec3 axis = normalize(cross(ortho, view));
        vec3 projected = normal - axis * dot(normal, axis);
        float projected_length = length(projected);
        float sign_n = sign(dot(ortho, projected));
        float cos_n = clamp(dot(projected, view) / projected_length, 0.0, 1.0);
        float n = sign_n * fast_acos(cos_n);
        float low0 = cos(n + 0.5 * PI);
        float low1 = cos(n - 0.5 * PI);
        float horizon0 = low0;
        float horizon1 = low1;
        for (int step = 0; step < STEPS; ++step) {
            float jitter = fract(step_noise + float(slice + step * STEPS) * 0.618033988749895);
            float s = (float(step) + jitter) / float(STEPS);
            s = s * s + min_s;
            vec2 offset = round(s * omega);
            vec2 pos0 = centre + offset;
            vec2 pos1 = centre - offset;
            float d0 = depth_at(pos0);
            float d1 = depth_at(pos1);
            // Sky samples occlude nothing: they keep the low horizon.
            if (d0 > 0.0) {
                vec3 delta = view_position(floor(pos0) + 0.5, d0) - p;
                float dist = length(delta);
                float weight = clamp(dist * falloff_mul + falloff_add, 0.0, 1.0);
                horizon0 = max(horizon0, mix(low0, dot(delta / dist, view), weight));
            }
            if (d1 > 0.0) {
                vec3 delta = view_position(floor(pos1) + 0.5, d1) - p;
                float dist = length(delta);
                float weight = clamp(dist * falloff_mul + falloff_add, 0.0, 1.0);
                horizon1 = max(horizon1, mix(low1, dot(delta / dist, view), weight));
            }
        }
        float h0 = -fast_acos(horizon1);
        float h1 = fast_acos(horizon0);
        h0 = n + clamp(h0 - n, -0.5 * PI, 0.5 * PI);
        h1 = n + clamp(h1 - n, -0.5 * PI, 0.5 * PI);
        float arc0 = (cos_n + 2.0 * h0 * sin(n) - cos(2.0 * h0 - n)) / 4.0;
        float arc1 = (cos_n + 2.0 * h1 * sin(n) - cos(2.0 * h1 - n)) / 4.0;
        visibility += projected_length * (arc0 + arc1);
    }
    out_ao = clamp(visibility / float(SLICES), 0.0, 1.0);
}
