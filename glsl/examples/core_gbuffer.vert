#version 460
// examples/core_host.rs's G-buffer: reversed-Z depth (from the projection) and world normals.

layout(location = 0) in vec3 object_position;
layout(location = 1) in vec3 object_normal;

layout(push_constant) uniform Push {
    mat4 clip_from_object;
    // The inverse transpose of world_from_object (xyz columns): the slab and boxes are scaled
    // non-uniformly, which plain rotation of the normals would bend.
    mat4 world_normal_from_object;
} pc;

layout(location = 0) out vec3 world_normal;

void main() {
    world_normal = mat3(pc.world_normal_from_object) * object_normal;
    gl_Position = pc.clip_from_object * vec4(object_position, 1.0);
}
