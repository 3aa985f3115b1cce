#version 460
// 128-bit slab texels -> the brick slicemap the AO pass reads (src/passes/repack.rs), a storage
// buffer of 128-bit texels: one per brick of BRICK_X x BRICK_Y columns and window layer L, holding slices
// L * WINDOW_STRIDE .. + WINDOW_BITS - 1 of each column; column (i, j) of the brick at bit
// (i + j * BRICK_X) * WINDOW_BITS. Slices at or past the grid's count read 0.
//
// One invocation per brick and slab attachment: it loads its columns' texel of that attachment
// (and the next attachment's first word, for windows that straddle the two) once, and writes
// every window layer that starts inside the attachment.
//
// The slicemap is the union of two slab images: this frame's (moving objects) and the cached
// one of static objects; the flags say which hold anything, so an empty one is not read.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(set = 0, binding = 0, rgba32ui) uniform readonly uimage2DArray frame_slabs;
layout(set = 0, binding = 1, std430) writeonly buffer Bricks {
    uvec4 texels[]; // (layer * bricks_v + brick.y) * bricks_u + brick.x
} bricks;
layout(set = 0, binding = 2, rgba32ui) uniform readonly uimage2DArray static_slabs;

layout(push_constant) uniform Push {
    int slices;
    uint sources; // bit 0: frame slabs, bit 1: static slabs
    int bricks_u;
    int bricks_v;
    int layers;
    ivec2 first_brick; // the bricks repacked: first_brick .. first_brick + brick_count - 1
    ivec2 brick_count; // (all of them, or a cascade level's newly voxelized band)
} pc;

layout(constant_id = 0) const int BRICK_X = 4;
layout(constant_id = 1) const int BRICK_Y = 2;
layout(constant_id = 2) const int WINDOW_BITS = 16;
layout(constant_id = 3) const int WINDOW_STRIDE = 8;

const int COLUMNS = BRICK_X * BRICK_Y;
const int LAYERS_PER_ATTACHMENT = 128 / WINDOW_STRIDE;

uvec4 slab_texel(ivec3 p) {
    uvec4 t = uvec4(0u);
    if ((pc.sources & 1u) != 0u) {
        t |= imageLoad(frame_slabs, p);
    }
    if ((pc.sources & 2u) != 0u) {
        t |= imageLoad(static_slabs, p);
    }
    return t;
}

void main() {
    ivec3 invocation = ivec3(gl_GlobalInvocationID);
    ivec3 id = ivec3(invocation.xy + pc.first_brick, invocation.z);
    ivec3 out_size = ivec3(pc.bricks_u, pc.bricks_v, pc.layers);
    ivec3 slab_size = imageSize(frame_slabs);
    if (any(greaterThanEqual(invocation.xy, pc.brick_count))
        || any(greaterThanEqual(id.xy, out_size.xy))) {
        return;
    }
    int attachment = id.z;
    // Slices attachment * 128 .. + 159 of each column: its texel, then the next one's x word.
    uint words[COLUMNS * 5];
    for (int col = 0; col < COLUMNS; ++col) {
        ivec2 column = id.xy * ivec2(BRICK_X, BRICK_Y) + ivec2(col % BRICK_X, col / BRICK_X);
        uvec4 t = uvec4(0u);
        uint next = 0u;
        if (all(lessThan(column, slab_size.xy))) {
            t = slab_texel(ivec3(column, attachment));
            if (attachment + 1 < slab_size.z) {
                next = slab_texel(ivec3(column, attachment + 1)).x;
            }
        }
        words[col * 5 + 0] = t.x;
        words[col * 5 + 1] = t.y;
        words[col * 5 + 2] = t.z;
        words[col * 5 + 3] = t.w;
        words[col * 5 + 4] = next;
    }
    uint window_mask = WINDOW_BITS >= 32 ? 0xffffffffu : ((1u << uint(WINDOW_BITS)) - 1u);
    for (int k = 0; k < LAYERS_PER_ATTACHMENT; ++k) {
        int layer = attachment * LAYERS_PER_ATTACHMENT + k;
        if (layer >= out_size.z) {
            break;
        }
        int start = k * WINDOW_STRIDE; // slice within the attachment
        int q = start >> 5, shift = start & 31;
        // Slices of the window past the grid's last one are cleared.
        int valid = clamp(pc.slices - layer * WINDOW_STRIDE, 0, WINDOW_BITS);
        uint valid_mask = valid >= 32 ? 0xffffffffu : ((1u << uint(valid)) - 1u);
        uvec4 texel = uvec4(0u);
        for (int col = 0; col < COLUMNS; ++col) {
            uint lo = words[col * 5 + q] >> uint(shift);
            uint hi = shift == 0 ? 0u : words[col * 5 + q + 1] << uint(32 - shift);
            uint window = (lo | hi) & window_mask & valid_mask;
            int bit = col * WINDOW_BITS;
            texel[bit >> 5] |= window << uint(bit & 31);
        }
        bricks.texels[(layer * out_size.y + id.y) * out_size.x + id.x] = texel;
    }
}
