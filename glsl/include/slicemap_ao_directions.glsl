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

// The lift of the march's start above p along unit n (grid axes), in voxels: the extent of a
// voxel along n, |n.u| + |n.v| + |n.w|, which an open surface's voxels may stick out of its
// plane by, and 1/256 voxel for depth reconstruction error.
float slicemap_ao_cosine_lift(vec3 n) {
    return abs(n.x) + abs(n.y) + abs(n.z) + 1.0 / 256.0;
}
