#version 460

layout(location = 0) in vec3 world_normal;
layout(location = 1) in vec3 to_eye;

layout(location = 0) out vec4 out_normal;

void main() {
    // Vertex normals that cancel (n and -n on one triangle) interpolate to zero somewhere: the
    // face's own normal, from the derivatives of the position, stands in (and the direction to
    // the eye, should the triangle be degenerate), so that no NaN reaches the AO pass.
    // Derivatives outside the branch: they need the whole quad.
    vec3 face = cross(dFdx(to_eye), dFdy(to_eye));
    vec3 n = world_normal;
    if (!(dot(n, n) > 1e-24)) {
        n = face;
    }
    if (!(dot(n, n) > 1e-24)) {
        n = to_eye;
    }
    n = normalize(n);
    // Meshes of unknown winding: the normal of a visible surface faces the camera.
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    out_normal = vec4(n, 0.0);
}
