#version 460
// G-buffer: depth and a normal per pixel, in the conventions of a host engine (see
// GBufferLayout in src/gbuffer.rs).

layout(location = 0) in vec3 local_position;
layout(location = 1) in vec3 local_normal;

layout(push_constant) uniform Push {
    mat4 clip_from_local;
    vec4 eye_local;         // xyz: camera position in the object's local frame; w: normal encoding
    mat3 normal_from_local; // rotation from the object's frame to the G-buffer's normal space
} pc;

layout(location = 0) out vec3 normal;
layout(location = 1) out vec3 to_eye;
layout(location = 2) flat out uint encoding;

void main() {
    normal = pc.normal_from_local * local_normal;
    to_eye = pc.normal_from_local * (pc.eye_local.xyz - local_position);
    encoding = uint(pc.eye_local.w);
    gl_Position = pc.clip_from_local * vec4(local_position, 1.0);
}
