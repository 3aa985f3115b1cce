#version 460
#extension GL_GOOGLE_include_directive : require
// examples/forward_query.rs's transparent pass. Vertices 0-3 of an instance: a camera-facing
// particle quad about its centre (the particle buffer's xyz), darkened by the AO there, which
// this shader queries once a vertex and writes back (w) for the host to check. Vertices 4-7:
// the glass pane, whose fragment shader queries the AO at each of its pixels.
#define SLICEMAP_AO_SET 0
#include "slicemap_ao.glsl"

layout(push_constant) uniform Push {
    mat4 clip_from_world;
    vec4 right;     // xyz: the camera's right, world space; w: a particle's half size
    vec4 up;        // xyz: the camera's up, world space
    vec4 glass_min; // xyz: the pane's lower corner; the pane lies in the plane z = glass_min.z
    vec4 glass_max; // xy: its upper corner
} pc;

// Per particle: its centre (xyz, written by the host) and the AO there (w, written here).
layout(set = 1, binding = 0, std430) buffer Particles {
    vec4 particle[];
};

layout(location = 0) out vec3 world_pos;
// -1 to 1 across a particle's quad.
layout(location = 1) out vec2 corner;
// The particle's AO; negative on the glass.
layout(location = 2) flat out float particle_ao;

void main() {
    // A triangle strip of 4: (0, 0), (1, 0), (0, 1), (1, 1).
    vec2 c = vec2(gl_VertexIndex & 1, (gl_VertexIndex >> 1) & 1);
    corner = c * 2.0 - 1.0;
    if (gl_VertexIndex >= 4) {
        world_pos = vec3(mix(pc.glass_min.xy, pc.glass_max.xy, c), pc.glass_min.z);
        particle_ao = -1.0;
    } else {
        vec3 centre = particle[gl_InstanceIndex].xyz;
        float ao = slicemap_ao_point(centre);
        particle[gl_InstanceIndex].w = ao;
        world_pos = centre + pc.right.w * (corner.x * pc.right.xyz + corner.y * pc.up.xyz);
        particle_ao = ao;
    }
    gl_Position = pc.clip_from_world * vec4(world_pos, 1.0);
}
