#version 460

layout(location = 0) in vec3 world_normal;
layout(location = 1) in vec3 to_eye;

layout(location = 0) out vec4 out_normal;

void main() {
    vec3 n = normalize(world_normal);
    // Meshes of unknown winding: the normal of a visible surface faces the camera.
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    out_normal = vec4(n, 0.0);
}
