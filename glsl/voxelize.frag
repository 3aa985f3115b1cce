#version 460
// Solid slicemap: each fragment XORs in the bits of every slice at or behind it. Along a
// column, the crossings of a closed surface then leave set exactly the slices between an
// entry and an exit.
//
// Rounding: bit s is set by a crossing at depth w when the slice's centre s + 0.5 >= w, so a
// solid spanning [w0, w1) ends up with the slices whose centres lie in [w0, w1).

#extension GL_GOOGLE_include_directive : require
#include "slab_bits.glsl"

layout(location = 0) noperspective in float depth_voxels;

void main() {
    // First slice whose centre is at or behind the surface; clamped so that the int
    // conversion is defined for any depth.
    int first = int(ceil(clamp(depth_voxels, -2.0, 2048.0) - 0.5));
    // No end: every slice from `first` on (past the last slab's slices).
    write_slices(first, 4096);
}
