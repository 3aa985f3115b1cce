// Unit vectors as the shaders store them: the octahedral encoding (Cigolle et al. 2014),
// signed, in xy (the G-buffer's normals, the bent normals, the half-resolution samples'
// planes), and the normal image's three encodings.

vec2 octahedral_encode(vec3 n) {
    vec2 e = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    if (n.z < 0.0) {
        e = (1.0 - abs(e.yx)) * vec2(e.x >= 0.0 ? 1.0 : -1.0, e.y >= 0.0 ? 1.0 : -1.0);
    }
    return e;
}

// The vector of an encoding, not normalized.
vec3 octahedral_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    float f = max(-n.z, 0.0);
    n.xy += vec2(n.x >= 0.0 ? -f : f, n.y >= 0.0 ? -f : f);
    return n;
}

// A normal image's texel, in `encoding` (src/passes/ao.rs, NormalEncoding): 0 xyz signed,
// 1 xyz unorm (n * 0.5 + 0.5), 2 octahedral; not normalized.
vec3 decode_normal(vec4 t, uint encoding) {
    if (encoding == 1u) {
        return t.xyz * 2.0 - 1.0;
    }
    if (encoding == 2u) {
        return octahedral_decode(t.xy);
    }
    return t.xyz;
}
