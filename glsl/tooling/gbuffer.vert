#version 460
// G-buffer: depth and a normal per pixel, in the conventions of a host engine (see
// GBufferLayout in src/gbuffer.rs).

layout(location = 0) in vec3 local_position;
layout(location = 1) in vec3 local_normal;

layout(push_constant) uniform Push {
    mat4 clip_from_local;
    vec4 eye_local;         // xyz: camera position in the object's local frame, or the direction
                            // toward it when orthographic; w: normal encoding, + 4 if orthographic
    mat3 normal_from_local; // rotation from the object's frame to the G-buffer's normal space
} pc;

layout(location = 0) out vec3 normal;
layout(location = 1) out vec3 to_eye;
layout(location = 2) flat out uint encoding;
layout(location = 3) out vec3 position; // in the normal space, for the face normal

void main() {
    normal = pc.normal_from_local * local_normal;
    uint code = uint(pc.eye_local.w);
    // Orthographic: every point sees the camera in the same direction.
    float perspective = (code & 4u) != 0u ? 0.0 : 1.0;
    to_eye = pc.normal_from_local * (pc.eye_local.xyz - perspective * local_position);
    position = pc.normal_from_local * local_position;
    encoding = code & 3u;
    gl_Position = pc.clip_from_local * vec4(local_position, 1.0);
}
