// How much of a shaded point a cascade level takes, shared by the AO pass (glsl/ao.frag) and
// the host-shader queries (slicemap_ao.glsl).

// The share a_j in [0, 1] of the level whose window spans `extent_band.xyz` voxels (blend band
// `extent_band.w` voxels) for what the estimator reads: `reach` voxels about `c` (the level's
// window voxels). It rises from 0 where that comes within a voxel of the window's border to 1
// a band further in. `open_sides`: bit i (u, v, w) when the window's low side along axis i
// lies past the scene's bounds (padded by R), bit 3 + i for its high side; nothing lies beyond
// such a side, so it is no border.
float slicemap_ao_level_share(vec3 c, float reach, vec4 extent_band, int open_sides) {
    vec3 low = c - reach - 1.0;
    vec3 high = extent_band.xyz - c - reach - 1.0;
    low = mix(low, vec3(1.0e30), notEqual(ivec3(open_sides) & ivec3(1, 2, 4), ivec3(0)));
    high = mix(high, vec3(1.0e30), notEqual(ivec3(open_sides) & ivec3(8, 16, 32), ivec3(0)));
    vec3 room = min(low, high);
    return clamp(min(min(room.x, room.y), room.z) / extent_band.w, 0.0, 1.0);
}
