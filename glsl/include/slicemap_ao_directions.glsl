// The cosine estimator's direction set and march start, shared by the AO pass
// (glsl/ao_cosine.glsl) and the host-shader queries (slicemap_ao.glsl).

// The tangent frame (t, b, n) of unit n, continuous everywhere but at n = -w (Frisvad 2012,
// with the branch of Duff et al. 2017 at the singularity).
void slicemap_ao_tangent_frame(vec3 n, out vec3 t, out vec3 b) {
    if (n.z < -0.9999999) {
        t = vec3(0.0, -1.0, 0.0);
        b = vec3(-1.0, 0.0, 0.0);
        return;
    }
    float a = 1.0 / (1.0 + n.z);
    float c = -n.x * n.y * a;
    t = vec3(1.0 - n.x * n.x * a, c, -n.x);
    b = vec3(c, 1.0 - n.y * n.y * a, -n.y);
}

// Direction k of a set of `count` in the frame (t, b, n): a spherical Fibonacci set mapped to
// the cosine-weighted hemisphere (u = (k + 1/2) / count, radius sqrt(u) on the unit disk at
// the golden angle times k, lifted to the hemisphere).
vec3 slicemap_ao_cosine_direction(int k, int count, vec3 t, vec3 b, vec3 n) {
    float u = (float(k) + 0.5) / float(count);
    float r = sqrt(u);
    // The golden angle, 2 pi (2 - golden ratio).
    float phi = 2.39996322972865332 * float(k);
    return t * (r * cos(phi)) + b * (r * sin(phi)) + n * sqrt(1.0 - u);
}

// The index in the set of the i-th direction that a pixel of `phase` (of `phases` interleaved
// subsets) marches: phases i + (phase + skew i) mod phases. Each pixel takes one direction of
// every run of `phases`, so the runs' radii stratify its directions. With 16 phases and no
// skew, a pixel's successive directions would turn by 16 golden angles, 40 degrees: a spiral
// arm on one side of the disk, whose bent normal (the pixel's own directions, not resolved)
// reads 14.4 degrees off the ray-traced one on `builtin:default` (tests/cosine.rs). A skew of 7
// turns them by 23 golden angles (283 degrees; 7, 243, where it wraps): 8.3 degrees. Skews 4,
// 12 and 15 spread the directions as well (8.0 and 8.1 degrees with 12 and 15) but read up to
// 0.08 worse on `builtin:city2km` from 50 and 60 up (docs/cosine-estimator.md). With 4 phases,
// 4 golden angles turn 190 degrees already.
int slicemap_ao_cosine_index(int i, int phase, int phases) {
    int skew = phases == 16 ? 7 : 0;
    return phases * i + (phase + skew * i) % phases;
}

// The extent of a voxel along unit n (grid axes), |n.u| + |n.v| + |n.w|, in voxels.
float slicemap_ao_voxel_extent(vec3 n) {
    return abs(n.x) + abs(n.y) + abs(n.z);
}

// The march's start above p along unit n (grid axes), in voxels: half the voxel's extent
// along n, and 1/256 voxel for depth reconstruction error. From there on no sample lies in a
// solid's own voxels (filled by their centres).
float slicemap_ao_cosine_lift(vec3 n) {
    return 0.5 * slicemap_ao_voxel_extent(n) + 1.0 / 256.0;
}

// Whether filled voxel v blocks the march from p (voxels) with unit normal n (grid axes): its
// centre lies more than the voxel's extent along n (and 1/256 voxel) above p's tangent plane.
// The surface's own voxels lie within that: an open surface's (every voxel its faces meet)
// within half the extent, a thin solid's (its mid-surface drawn at least a voxel wide, its
// sample points jittered by up to a voxel) within the whole. So an open plane of any
// orientation reads 1, and a solid that rises from the surface (a kerb beside a road) blocks
// with its voxels above that.
bool slicemap_ao_cosine_blocks(ivec3 v, vec3 p, vec3 n) {
    return dot(n, vec3(v) + 0.5 - p) > slicemap_ao_voxel_extent(n) + 1.0 / 256.0;
}
