#version 460
#extension GL_GOOGLE_include_directive : require
// COUNT_LOADS (0 or 1, defined by build.rs): the instrumented variant, which counts slicemap
// loads into `counter`.
// The reference path: volumetric ambient occlusion from the bytes slicemap (one R8 texel per
// column and 8 slices), the first layout, kept to check the brick layout's shader (ao.frag)
// against. Same push block, constants and counter as ao.frag; full resolution only.
//
// Volumetric ambient occlusion from the repacked slicemap (Cox and Kautz; volumetric AO after
// Szirmay-Kalos et al. 2010): the empty fraction of the tangent sphere of radius R whose
// centre sits R (plus a half-voxel offset, see below) above the shaded point along its normal.
//
// Dense sampling: every slicemap column (u, v) whose centre lies within R of the sphere's
// centre contributes its chord through the sphere, [c.w - h, c.w + h] with h^2 = R^2 - d^2.
// Voxels are boxes along w and points in (u, v): a filled voxel k contributes its overlap with
// the chord. The estimate is continuous in the sphere's centre (a column enters with a chord of
// zero length, a voxel with zero overlap), so AO does not jump as the centre crosses voxels.
// Each column costs one or two R8 loads at R = 4 voxels (52 or 104 loads per pixel).
//
// The offset: voxel k is filled when its centre is inside a solid, so filled boxes may stick
// out of the true surface by up to half a voxel along w. Lifting the sphere by half a voxel
// along the normal keeps them out of it (an open plane of any orientation gives exactly 1) and
// leaves room for depth-reconstruction error; surfaces the sphere should touch are unchanged
// when they are perpendicular to the shaded surface (the wall profile).

layout(set = 0, binding = 0) uniform sampler2D depth_image;
layout(set = 0, binding = 1) uniform sampler2D normal_image;
// The bytes layout's storage: 128-bit texels of 16 columns along u, one byte (8 slices) each.
// texel (layer * rows + j) * texels_u + i / 16, a uniform texel buffer.
layout(set = 0, binding = 2) uniform usamplerBuffer slicemap;

#if COUNT_LOADS
layout(set = 0, binding = 3, std430) buffer LoadCounter {
    uint totals[4];
    vec4 per_pixel[];
} counter;
#endif

layout(push_constant) uniform Push {
    mat4 voxel_from_ndc;   // (ndc.x, ndc.y, depth, 1) -> homogeneous (u, v, w) voxel coordinates
    mat3 grid_from_normal; // the normal image's space (world or view) -> (u, v, w) directions
    float far_depth;       // the depth of "no geometry": 0 with reversed Z, 1 without
    int texels_u;          // the slicemap's size: texels along u, rows along v, byte layers
    int rows;
    int layers;
} pc;

// Byte `layer` of column (i, j): slices 8 * layer .. 8 * layer + 7.
uint slice_byte(int i, int j, int layer) {
    uvec4 t = texelFetch(slicemap, (layer * pc.rows + j) * pc.texels_u + (i >> 4));
    int bit = (i & 15) * 8;
    return (t[bit >> 5] >> uint(bit & 31)) & 0xffu;
}

layout(constant_id = 1) const float RADIUS = 4.0;
layout(constant_id = 2) const float OFFSET = 0.50390625;

// The normal image's encoding: 0 xyz signed, 1 xyz unorm (n * 0.5 + 0.5), 2 octahedral. A
// specialization constant, so that the decoding the host does not use is compiled out.
layout(constant_id = 0) const uint ENCODING = 0u;
// Multi-bounce (see include/slicemap_ao_multi_bounce.glsl): the albedo, or negative for none.
layout(constant_id = 15) const float ALBEDO = -1.0;

#include "slicemap_ao_multi_bounce.glsl"
#include "normals.glsl"

layout(location = 0) out float out_ao;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    float depth = texelFetch(depth_image, px, 0).r;
    // The cleared depth: this pixel sees no geometry and does no AO work.
    if (depth == pc.far_depth) {
        out_ao = 1.0;
        return;
    }
    vec2 ndc = (vec2(px) + 0.5) / vec2(textureSize(depth_image, 0)) * 2.0 - 1.0;
    vec4 h = pc.voxel_from_ndc * vec4(ndc, depth, 1.0);
    vec3 p = h.xyz / h.w;
    vec3 n = normalize(pc.grid_from_normal * decode_normal(texelFetch(normal_image, px, 0), ENCODING));
    float R = RADIUS;
    vec3 c = p + (R + OFFSET) * n;
    uint loads = 0u;
    ivec3 grid = ivec3(pc.texels_u * 16, pc.rows, pc.layers * 8);
    // A non-finite centre, or a sphere wholly outside the grid: nothing to sample (and loop
    // bounds from it would be meaningless).
    if (any(isnan(c)) || any(isinf(c))) {
        out_ao = 1.0;
        return;
    }
    if (any(lessThan(c + R, vec3(0.0))) || any(greaterThan(c - R, vec3(grid)))) {
#if COUNT_LOADS
        atomicAdd(counter.totals[1], 1u);
        counter.per_pixel[px.y * textureSize(depth_image, 0).x + px.x] = vec4(c, 1.0);
#endif
        out_ao = 1.0;
        return;
    }

    ivec3 size = ivec3(pc.texels_u * 16, pc.rows, pc.layers);
    int slices = size.z * 8;
    float occupied = 0.0;
    float total = 0.0;
    int i0 = int(floor(c.x - R)), i1 = int(floor(c.x + R));
    int j0 = int(floor(c.y - R)), j1 = int(floor(c.y + R));
    for (int i = i0; i <= i1; ++i) {
        float du = float(i) + 0.5 - c.x;
        for (int j = j0; j <= j1; ++j) {
            float dv = float(j) + 0.5 - c.y;
            float d2 = du * du + dv * dv;
            if (d2 >= R * R) {
                continue;
            }
            float half_chord = sqrt(R * R - d2);
            total += 2.0 * half_chord;
            // Outside the grid is empty space.
            if (i < 0 || j < 0 || i >= size.x || j >= size.y) {
                continue;
            }
            float w0 = c.z - half_chord, w1 = c.z + half_chord;
            int k0 = int(floor(w0)), k1 = int(floor(w1));
            int a = max(k0, 0), b = min(k1, slices - 1);
            if (a > b) {
                continue;
            }
            uint first_byte = 0u, last_byte = 0u;
            int count = 0;
            for (int layer = a >> 3; layer <= (b >> 3); ++layer) {
                uint byte = slice_byte(i, j, layer);
                loads += 1u;
                int lo = max(a - layer * 8, 0), hi = min(b - layer * 8, 7);
                uint mask = ((2u << uint(hi)) - 1u) & ~((1u << uint(lo)) - 1u);
                count += bitCount(byte & mask);
                if (layer == (a >> 3)) first_byte = byte;
                last_byte = byte;
            }
            occupied += float(count);
            // The end voxels count only their overlap with the chord.
            if (k0 == a && ((first_byte >> uint(a & 7)) & 1u) != 0u) {
                occupied -= w0 - float(k0);
            }
            if (k1 == b && ((last_byte >> uint(b & 7)) & 1u) != 0u) {
                occupied -= float(k1 + 1) - w1;
            }
        }
    }
#if COUNT_LOADS
    {
        atomicAdd(counter.totals[0], loads);
        atomicAdd(counter.totals[1], 1u);
        counter.per_pixel[px.y * textureSize(depth_image, 0).x + px.x] = vec4(c, float(loads + 1u));
    }
#endif
    float ao = total > 0.0 ? clamp(1.0 - occupied / total, 0.0, 1.0) : 1.0;
    out_ao = ALBEDO >= 0.0 ? slicemap_ao_multi_bounce(ao, ALBEDO) : ao;
}
