#version 460
// Solid slicemap: each fragment XORs in the bits of every slice at or behind it. Along a
// column, the crossings of a closed surface then leave set exactly the slices between an
// entry and an exit.
//
// Bit layout: slice s lives in attachment s / 128, channel (s % 128) / 32, bit s % 32.
// Rounding: bit s is set by a crossing at depth w when the slice's centre s + 0.5 >= w, so a
// solid spanning [w0, w1) ends up with the slices whose centres lie in [w0, w1).
//
// ATTACHMENTS (1..8) is defined by build.rs: one module per attachment count.

#ifndef ATTACHMENTS
#error "build.rs defines ATTACHMENTS"
#endif

layout(location = 0) noperspective in float depth_voxels;

layout(location = 0) out uvec4 slab0;
#if ATTACHMENTS > 1
layout(location = 1) out uvec4 slab1;
#endif
#if ATTACHMENTS > 2
layout(location = 2) out uvec4 slab2;
#endif
#if ATTACHMENTS > 3
layout(location = 3) out uvec4 slab3;
#endif
#if ATTACHMENTS > 4
layout(location = 4) out uvec4 slab4;
#endif
#if ATTACHMENTS > 5
layout(location = 5) out uvec4 slab5;
#endif
#if ATTACHMENTS > 6
layout(location = 6) out uvec4 slab6;
#endif
#if ATTACHMENTS > 7
layout(location = 7) out uvec4 slab7;
#endif

// Bits s >= first of the 32 slices starting at `base`.
uint word_mask(int first, int base) {
    int shift = first - base;
    return shift <= 0 ? 0xffffffffu : (shift >= 32 ? 0u : (0xffffffffu << uint(shift)));
}

uvec4 slab_mask(int first, int slab) {
    int base = slab * 128;
    return uvec4(word_mask(first, base), word_mask(first, base + 32), word_mask(first, base + 64), word_mask(first, base + 96));
}

void main() {
    // First slice whose centre is at or behind the surface; clamped so that the int
    // conversion is defined for any depth.
    int first = int(ceil(clamp(depth_voxels, -2.0, 2048.0) - 0.5));
    slab0 = slab_mask(first, 0);
#if ATTACHMENTS > 1
    slab1 = slab_mask(first, 1);
#endif
#if ATTACHMENTS > 2
    slab2 = slab_mask(first, 2);
#endif
#if ATTACHMENTS > 3
    slab3 = slab_mask(first, 3);
#endif
#if ATTACHMENTS > 4
    slab4 = slab_mask(first, 4);
#endif
#if ATTACHMENTS > 5
    slab5 = slab_mask(first, 5);
#endif
#if ATTACHMENTS > 6
    slab6 = slab_mask(first, 6);
#endif
#if ATTACHMENTS > 7
    slab7 = slab_mask(first, 7);
#endif
}
