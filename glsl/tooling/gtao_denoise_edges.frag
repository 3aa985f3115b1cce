#version 460
// The depth edges XeGTAO's spatial denoiser weighs by (XeGTAO_CalculateEdges and
// XeGTAO_PackEdges): per pixel, how much each 4-neighbour (left, right, top, bottom) lies on the
// pixel's surface, from view-space depth with the local slope taken out, 2 bits each in one
// R8_UNORM texel. XeGTAO computes them in its main pass; here they are the first draw of the
// denoise pass, so that GTAO without the denoiser pays nothing for them.
#extension GL_GOOGLE_include_directive : require
#include "screen_space.glsl"

// View distance of a pixel, clamped to the image (XeGTAO's point-clamp reads); sky is far
// beyond anything, so it never reads as the same surface.
float view_z(ivec2 p) {
    p = clamp(p, ivec2(0), ivec2(image_size()) - 1);
    float depth = texelFetch(depth_image, p, 0).r;
    return depth > 0.0 ? view_distance(depth) : 1e30;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float centre = view_z(px);
    vec4 lrtb = vec4(view_z(px + ivec2(-1, 0)), view_z(px + ivec2(1, 0)),
                     view_z(px + ivec2(0, -1)), view_z(px + ivec2(0, 1))) - centre;
    float slope_lr = (lrtb.y - lrtb.x) * 0.5;
    float slope_tb = (lrtb.w - lrtb.z) * 0.5;
    vec4 slope_adjusted = lrtb + vec4(slope_lr, -slope_lr, slope_tb, -slope_tb);
    lrtb = min(abs(lrtb), abs(slope_adjusted));
    vec4 edges = clamp(1.25 - lrtb / (centre * 0.011), 0.0, 1.0);
    edges = round(edges * 2.9);
    out_ao = dot(edges, vec4(64.0, 16.0, 4.0, 1.0) / 255.0);
}
