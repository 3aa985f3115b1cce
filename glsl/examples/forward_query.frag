#version 460
#extension GL_GOOGLE_include_directive : require
// examples/forward_query.rs's transparent pass, alpha-blended: particles are soft discs shaded
// by the AO their vertex shader queried at their centre; the glass pane (facing +z, towards
// the camera) queries the AO at each of its pixels.
#define SLICEMAP_AO_SET 0
#include "slicemap_ao.glsl"

layout(location = 0) in vec3 world_pos;
layout(location = 1) in vec2 corner;
layout(location = 2) flat in float particle_ao;

layout(location = 0) out vec4 colour;

void main() {
    if (particle_ao < 0.0) {
        float ao = slicemap_ao(world_pos, vec3(0.0, 0.0, 1.0));
        colour = vec4(vec3(0.6, 0.8, 0.9) * ao, 0.4);
        return;
    }
    float r2 = dot(corner, corner);
    if (r2 > 1.0) {
        discard;
    }
    colour = vec4(vec3(0.95, 0.9, 0.85) * particle_ao, 0.7 * (1.0 - r2));
}
