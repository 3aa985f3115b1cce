#version 460
// G-buffer: depth (reversed Z) and a world-space normal per pixel.

layout(location = 0) in vec3 local_position;
layout(location = 1) in vec3 normal;

layout(push_constant) uniform Push {
    mat4 clip_from_local;
    vec4 eye_local;        // camera position in the object's local frame
    mat3 world_from_local; // rotation part of the object's transform
} pc;

layout(location = 0) out vec3 world_normal;
layout(location = 1) out vec3 to_eye;

void main() {
    world_normal = pc.world_from_local * normal;
    to_eye = pc.world_from_local * (pc.eye_local.xyz - local_position);
    gl_Position = pc.clip_from_local * vec4(local_position, 1.0);
}
