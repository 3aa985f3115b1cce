#version 460
#extension GL_GOOGLE_include_directive : require
// The host-shader queries (include/slicemap_ao.glsl) at a list of points: what
// `render --query-points` writes and what the tests compare with the AO pass.
#define SLICEMAP_AO_SET 1
#include "slicemap_ao.glsl"

layout(local_size_x = 64) in;

// Per point: (x, y, z, phase) and (nx, ny, nz, phases), world space. phases 0: a point query
// (no normal); else the surface query over the directions of `phase` of `phases` (1: all).
layout(set = 0, binding = 0, std430) readonly buffer Points {
    vec4 data[];
} points;
// Per point: (AO, bent normal xyz); the bent normal is 0 for point queries and for a subset of
// the directions.
layout(set = 0, binding = 1, std430) writeonly buffer Results {
    vec4 data[];
} results;

layout(push_constant) uniform Push {
    uint count;
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.count) {
        return;
    }
    vec4 position = points.data[2 * i];
    vec4 normal = points.data[2 * i + 1];
    int phases = int(normal.w);
    vec4 result;
    if (phases == 0) {
        result = vec4(slicemap_ao_point(position.xyz), vec3(0.0));
    } else if (phases == 1) {
        vec3 bent;
        float ao = slicemap_ao_bent(position.xyz, normal.xyz, bent);
        result = vec4(ao, bent);
    } else {
        float ao = slicemap_ao_directions(position.xyz, normal.xyz, int(position.w), phases);
        result = vec4(ao, vec3(0.0));
    }
    results.data[i] = result;
}
