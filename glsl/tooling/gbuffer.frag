#version 460
#extension GL_GOOGLE_include_directive : require

layout(location = 0) in vec3 normal;  // in the G-buffer's normal space (world or view)
layout(location = 1) in vec3 to_eye;  // same space
layout(location = 2) flat in uint encoding;
layout(location = 3) in vec3 position; // same space

layout(location = 0) out vec4 out_normal;

#include "normals.glsl"

void main() {
    // Vertex normals that cancel (n and -n on one triangle) interpolate to zero somewhere: the
    // face's own normal, from the derivatives of the position, stands in (and the direction to
    // the eye, should the triangle be degenerate), so that no NaN reaches the AO pass.
    // Derivatives outside the branch: they need the whole quad.
    vec3 face = cross(dFdx(position), dFdy(position));
    vec3 n = normal;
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
    if (encoding == 1u) {
        out_normal = vec4(n * 0.5 + 0.5, 0.0);
    } else if (encoding == 2u) {
        out_normal = vec4(octahedral_encode(n), 0.0, 0.0);
    } else {
        out_normal = vec4(n, 0.0);
    }
}
