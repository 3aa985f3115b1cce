#version 460

layout(location = 0) in vec3 normal;  // in the G-buffer's normal space (world or view)
layout(location = 1) in vec3 to_eye;  // same space
layout(location = 2) flat in uint encoding;
layout(location = 3) in vec3 position; // same space

layout(location = 0) out vec4 out_normal;

// Octahedral encoding (Cigolle et al. 2014), signed, in xy.
vec2 octahedral(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 p = n.xy;
    if (n.z < 0.0) {
        p = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    }
    return p;
}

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
        out_normal = vec4(octahedral(n), 0.0, 0.0);
    } else {
        out_normal = vec4(n, 0.0);
    }
}
