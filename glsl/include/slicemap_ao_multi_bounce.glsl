// Multi-bounce AO (Jimenez et al. 2016, "Practical Real-Time Strategies for Accurate Indirect
// Occlusion", the GTAO paper): the light that reaches a point after bouncing off surfaces of
// albedo A, as a cubic fit in the AO x. max(x, .) keeps it from darkening: with A = 0 the cubic
// lies up to 0.044 below x and at most 1.3e-6 above it, so A = 0 leaves the AO as it is. x = 0
// gives 0 for every A; x = 1 gives 0.9996 + 0.0005 A, so 1 stays 1 (1.0001 at A = 1, which a
// UNORM output clamps).
float slicemap_ao_multi_bounce(float x, float albedo) {
    float a = 2.0404 * albedo - 0.3324;
    float b = -4.7951 * albedo + 0.6417;
    float c = 2.7552 * albedo + 0.6903;
    return max(x, ((x * a + b) * x + c) * x);
}
