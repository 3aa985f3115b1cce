#version 460
// What the frame sees, for placing each cascade level (src/passes/view_range.rs). Every visible
// pixel (one in STRIDE x STRIDE) is unprojected to the cascade's lattice and counted, at every
// level, in three histograms: across the depth axis, in its cell of a CELLS x CELLS grid around
// the eye (cells of 1/16 of the level's window along u and v), once for every point and once
// for points within the level's current slices along w; along it, in its bin of the level's w
// (8 voxels or more a bin), for points within the level's current columns. The module places
// each level's window over the most pixels it can hold, a frame or more later.

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const int STRIDE = 2;
layout(constant_id = 1) const int CELLS = 48;
layout(constant_id = 2) const int BINS = 512;

layout(set = 0, binding = 0) uniform sampler2D depth_image;

struct Level {
    ivec2 start;       // the window's first column (u, v), in the level's lattice
    int bin_base;      // the w index of bin 0, in the level's lattice
    int bin_log2;      // log2 of a bin's voxels along w
    ivec2 cell_origin; // the first column of cell (0, 0), in the level's lattice
    ivec2 cell_size;   // a cell's columns along u and v
    ivec2 slices;      // the window's w indices [x, y), in the level's lattice
};

layout(set = 0, binding = 1, std430) buffer Seen {
    mat4 voxel_from_ndc; // (ndc.x, ndc.y, depth, 1) -> homogeneous level-0 lattice coordinates
    ivec4 shape;         // levels, unused, columns along u, columns along v
    vec4 depth_model;    // x: the depth of "no geometry" (0 with reversed Z, 1 without)
    vec4 coarse_offset;  // xyz: the coarser levels' lattice from level 0's, in its voxels
    Level levels[6];
    uint counts[];       // per level: BINS bins along w, then CELLS x CELLS cells (row by row),
                         // then the cells of points within the level's slices
} seen;

void main() {
    ivec2 size = textureSize(depth_image, 0);
    ivec2 px = ivec2(gl_GlobalInvocationID.xy) * STRIDE;
    if (px.x >= size.x || px.y >= size.y) {
        return;
    }
    float depth = texelFetch(depth_image, px, 0).r;
    if (depth == seen.depth_model.x) {
        return;
    }
    vec2 ndc = (vec2(px) + 0.5) / vec2(size) * 2.0 - 1.0;
    vec4 h = seen.voxel_from_ndc * vec4(ndc, depth, 1.0);
    vec3 p = h.xyz / h.w;
    // A non-finite point (a depth that unprojects to infinity, NaN input) is skipped.
    if (any(isnan(p)) || any(isinf(p))) {
        return;
    }
    int levels = min(seen.shape.x, 6);
    int stride = BINS + 2 * CELLS * CELLS;
    for (int l = 0; l < levels; l++) {
        vec3 q = floor((l == 0 ? p : p + seen.coarse_offset.xyz) / float(1 << l));
        // Beyond the exact range of the lattice: skipped.
        if (any(greaterThan(abs(q), vec3(16777216.0)))) {
            continue;
        }
        ivec3 c = ivec3(q);
        Level lv = seen.levels[l];
        int base = l * stride;
        ivec2 cell = (c.xy - lv.cell_origin) / lv.cell_size;
        if (all(greaterThanEqual(c.xy, lv.cell_origin)) && all(lessThan(cell, ivec2(CELLS)))) {
            int at = base + BINS + cell.y * CELLS + cell.x;
            atomicAdd(seen.counts[at], 1u);
            if (c.z >= lv.slices.x && c.z < lv.slices.y) {
                atomicAdd(seen.counts[at + CELLS * CELLS], 1u);
            }
        }
        ivec2 rel = c.xy - lv.start;
        if (any(lessThan(rel, ivec2(0))) || any(greaterThanEqual(rel, seen.shape.zw))) {
            continue;
        }
        int bin = (c.z - lv.bin_base) >> lv.bin_log2;
        if (c.z >= lv.bin_base && bin < BINS) {
            atomicAdd(seen.counts[base + bin], 1u);
        }
    }
}
