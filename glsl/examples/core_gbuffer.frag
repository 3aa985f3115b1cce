#version 460
// Unit world normals in xyz of an RGBA16F target: NormalEncoding::Xyz, NormalSpace::World.

layout(location = 0) in vec3 world_normal;

layout(location = 0) out vec4 out_normal;

void main() {
    out_normal = vec4(normalize(world_normal), 0.0);
}
