// Shared by the screen-space baselines (ssao.frag, gtao.frag): the G-buffer, the push block and
// view-space reconstruction. View space is the camera's (Camera::view): camera at the origin
// looking down -z, x right, y up; image rows grow downward.

layout(set = 0, binding = 0) uniform sampler2D depth_image;  // D32, reversed Z, infinite far
layout(set = 0, binding = 1) uniform sampler2D normal_image; // world-space normal

layout(push_constant) uniform Push {
    vec4 view_from_world_0; // rows of the view rotation (w unused)
    vec4 view_from_world_1;
    vec4 view_from_world_2;
    // x and y scales to NDC (perspective: f / aspect and f = 1 / tan(fovy / 2), at view
    // distance 1; orthographic: 2 / width, 2 / height), near plane, effect radius (world units)
    vec4 projection;
    vec4 depth_model; // x: 1 orthographic, 0 perspective; y: far plane (orthographic)
} pc;

layout(location = 0) out float out_ao;

const float PI = 3.14159265358979;

vec2 image_size() {
    return vec2(textureSize(depth_image, 0));
}

bool orthographic() {
    return pc.depth_model.x > 0.5;
}

// The view distance at a depth, reversed Z: perspective with an infinite far plane, depth =
// near / distance; orthographic, depth = (far - distance) / (far - near).
float view_distance(float depth) {
    float near = pc.projection.z;
    float far = pc.depth_model.y;
    return orthographic() ? far - depth * (far - near) : near / depth;
}

// How much a view-space length shrinks on screen at a view distance (the perspective divide).
float divide(float distance) {
    return orthographic() ? 1.0 : distance;
}

vec3 view_position(vec2 pixel, float depth) {
    vec2 ndc = pixel / image_size() * 2.0 - 1.0;
    float distance = view_distance(depth);
    float s = divide(distance);
    return vec3(ndc.x * s / pc.projection.x, -ndc.y * s / pc.projection.y, -distance);
}

// The pixel (continuous coordinates) a view-space point projects to.
vec2 pixel_of(vec3 v) {
    vec2 ndc = vec2(pc.projection.x * v.x, -pc.projection.y * v.y) / divide(-v.z);
    return (ndc * 0.5 + 0.5) * image_size();
}

// Unit vector from a view-space point toward the camera.
vec3 toward_camera(vec3 p) {
    return orthographic() ? vec3(0.0, 0.0, 1.0) : normalize(-p);
}

// Pixels per world unit at a view-space point (image height).
float pixels_per_unit(vec3 p) {
    return pc.projection.y * 0.5 * image_size().y / divide(-p.z);
}

// Depth at a pixel; off the screen reads as the background (depth 0, nothing there): the
// screen has no information beyond its edge, and a clamped read would put the edge pixel's
// surface off the slice and occlude an open plane near the border.
float depth_at(vec2 pixel) {
    ivec2 p = ivec2(floor(pixel));
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, ivec2(image_size())))) {
        return 0.0;
    }
    return texelFetch(depth_image, p, 0).r;
}

vec3 view_normal(ivec2 px) {
    vec3 n = normalize(texelFetch(normal_image, px, 0).xyz);
    return normalize(vec3(dot(pc.view_from_world_0.xyz, n), dot(pc.view_from_world_1.xyz, n),
                          dot(pc.view_from_world_2.xyz, n)));
}

// Per-pixel noise in [0, 1) (PCG 3D hash): rotates kernels and jitters steps so that banding
// turns into noise. No spatial denoiser follows, so the noise counts in the error.
float noise(ivec2 px, uint k) {
    uvec3 v = uvec3(px, k) * 1664525u + 1013904223u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    v ^= v >> 16u;
    v.x += v.y * v.z; v.y += v.z * v.x; v.z += v.x * v.y;
    return float(v.x >> 8u) * (1.0 / 16777216.0);
}
