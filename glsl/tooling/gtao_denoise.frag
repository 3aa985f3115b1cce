#version 460
// XeGTAO's spatial denoiser (XeGTAO_Denoise), one pass as XeGTAO's High preset runs it (the
// final pass, blur beta 1.2): the pixel's AO averaged with its 3 x 3 neighbours, each weighted
// by the depth edges between them (gtao_denoise_edges.frag: the centre's and its 4-neighbours',
// a 5 x 5 diamond of depths), made symmetric, with a little leak for pixels boxed in by edges.
// One pixel per invocation (XeGTAO does two, for its gathers); the arithmetic is XeGTAO's.
#extension GL_GOOGLE_include_directive : require
#include "screen_space.glsl"

layout(set = 0, binding = 2) uniform sampler2D edges_image; // packed, R8_UNORM
layout(set = 0, binding = 3) uniform sampler2D raw_ao;      // GTAO's main pass

const float BLUR_BETA = 1.2; // XeGTAO's DenoiseBlurBeta (its final pass)
const float DIAGONAL_WEIGHT = 0.85 * 0.5;
const float LEAK_THRESHOLD = 2.5;
const float LEAK_STRENGTH = 0.5;

ivec2 clamped(ivec2 p) {
    return clamp(p, ivec2(0), ivec2(image_size()) - 1);
}

// Left, right, top, bottom, each 0, 1/3, 2/3 or 1 (XeGTAO_UnpackEdges).
vec4 edges_at(ivec2 p) {
    uint packed = uint(texelFetch(edges_image, clamped(p), 0).r * 255.0 + 0.5);
    return vec4(uvec4(packed >> 6u, packed >> 4u, packed >> 2u, packed) & 3u) / 3.0;
}

float ao_at(ivec2 p) {
    return texelFetch(raw_ao, clamped(p), 0).r;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    // Pixels that see no geometry stay unoccluded (the leak below would mix them in).
    if (texelFetch(depth_image, px, 0).r <= 0.0) {
        out_ao = 1.0;
        return;
    }
    ivec2 l = px + ivec2(-1, 0), r = px + ivec2(1, 0), t = px + ivec2(0, -1), b = px + ivec2(0, 1);
    vec4 edges_l = edges_at(l), edges_r = edges_at(r), edges_t = edges_at(t), edges_b = edges_at(b);
    // Edges are not quite symmetric (a left edge of the right pixel may differ from the right
    // edge of this one): the product makes them so.
    vec4 edges = edges_at(px) * vec4(edges_l.y, edges_r.x, edges_t.w, edges_b.z);
    float edginess = clamp(4.0 - LEAK_THRESHOLD - dot(edges, vec4(1.0)), 0.0, 1.0)
        / (4.0 - LEAK_THRESHOLD) * LEAK_STRENGTH;
    edges = clamp(edges + edginess, 0.0, 1.0);
    float weight_tl = DIAGONAL_WEIGHT * (edges.x * edges_l.z + edges.z * edges_t.x);
    float weight_tr = DIAGONAL_WEIGHT * (edges.z * edges_t.y + edges.y * edges_r.z);
    float weight_bl = DIAGONAL_WEIGHT * (edges.w * edges_b.x + edges.x * edges_l.w);
    float weight_br = DIAGONAL_WEIGHT * (edges.y * edges_r.w + edges.w * edges_b.y);

    float weight = BLUR_BETA;
    float sum = ao_at(px) * weight;
    vec4 cross_ao = vec4(ao_at(l), ao_at(r), ao_at(t), ao_at(b));
    sum += dot(cross_ao, edges);
    weight += dot(edges, vec4(1.0));
    vec4 diagonal_ao = vec4(ao_at(px + ivec2(-1, -1)), ao_at(px + ivec2(1, -1)),
                            ao_at(px + ivec2(-1, 1)), ao_at(px + ivec2(1, 1)));
    vec4 diagonal_weights = vec4(weight_tl, weight_tr, weight_bl, weight_br);
    sum += dot(diagonal_ao, diagonal_weights);
    weight += dot(diagonal_weights, vec4(1.0));
    out_ao = sum / weight;
}
