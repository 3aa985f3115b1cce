// The slabs as fragment outputs, and the masks of a run of slices. Included by the voxelizers.
//
// Bit layout: slice s lives in attachment s / 128, channel (s % 128) / 32, bit s % 32.
// ATTACHMENTS (1..8) is defined by build.rs: one module per attachment count.

#ifndef ATTACHMENTS
#error "build.rs defines ATTACHMENTS"
#endif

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

// Bits first <= s < end of slab `slab`.
uvec4 slab_mask(int first, int end, int slab) {
    int base = slab * 128;
    uvec4 from_first = uvec4(word_mask(first, base), word_mask(first, base + 32), word_mask(first, base + 64), word_mask(first, base + 96));
    uvec4 from_end = uvec4(word_mask(end, base), word_mask(end, base + 32), word_mask(end, base + 64), word_mask(end, base + 96));
    return from_first & ~from_end;
}

// Writes slice bits given as 32-bit words (word s / 32, bit s % 32) to every slab.
void write_slab_words(uint words[4 * ATTACHMENTS]) {
    slab0 = uvec4(words[0], words[1], words[2], words[3]);
#if ATTACHMENTS > 1
    slab1 = uvec4(words[4], words[5], words[6], words[7]);
#endif
#if ATTACHMENTS > 2
    slab2 = uvec4(words[8], words[9], words[10], words[11]);
#endif
#if ATTACHMENTS > 3
    slab3 = uvec4(words[12], words[13], words[14], words[15]);
#endif
#if ATTACHMENTS > 4
    slab4 = uvec4(words[16], words[17], words[18], words[19]);
#endif
#if ATTACHMENTS > 5
    slab5 = uvec4(words[20], words[21], words[22], words[23]);
#endif
#if ATTACHMENTS > 6
    slab6 = uvec4(words[24], words[25], words[26], words[27]);
#endif
#if ATTACHMENTS > 7
    slab7 = uvec4(words[28], words[29], words[30], words[31]);
#endif
}

// Writes the mask of slices first <= s < end to every slab (the logic op combines it).
void write_slices(int first, int end) {
    uint words[4 * ATTACHMENTS];
    for (int slab = 0; slab < ATTACHMENTS; ++slab) {
        uvec4 mask = slab_mask(first, end, slab);
        for (int c = 0; c < 4; ++c) {
            words[4 * slab + c] = mask[c];
        }
    }
    write_slab_words(words);
}
