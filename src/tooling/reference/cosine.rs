//! A CPU model of the AO pass's cosine estimator (`glsl/ao_cosine.glsl`), on a slicemap read
//! back from the GPU: the same directions, lift and march, in the same f32 arithmetic, so that
//! the GPU's image can be checked against it pixel by pixel.

use crate::passes::repack::SlicemapBits;
use crate::Estimator;
use glam::Vec3;

/// The golden angle, 2 pi (2 - golden ratio), as the shader writes it.
const GOLDEN_ANGLE: f32 = 2.399_963_3;

/// The shader's tangent frame of unit `n` (Frisvad 2012, with Duff et al.'s branch at -w).
fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    if n.z < -0.999_999_9 {
        return (Vec3::new(0.0, -1.0, 0.0), Vec3::new(-1.0, 0.0, 0.0));
    }
    let a = 1.0 / (1.0 + n.z);
    let c = -n.x * n.y * a;
    (
        Vec3::new(1.0 - n.x * n.x * a, c, -n.x),
        Vec3::new(c, 1.0 - n.y * n.y * a, -n.y),
    )
}

/// Direction `k` of a set of `count` directions, in the frame (t, b, n).
fn cosine_direction(k: u32, count: u32, t: Vec3, b: Vec3, n: Vec3) -> Vec3 {
    let u = (k as f32 + 0.5) / count as f32;
    let r = u.sqrt();
    let phi = GOLDEN_ANGLE * k as f32;
    t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u).sqrt()
}

/// The set index of the i-th direction of `phase` (of `phases`), as
/// `slicemap_ao_cosine_index` (glsl/include/slicemap_ao_directions.glsl) gives it.
fn cosine_index(i: u32, phase: u32, phases: u32) -> u32 {
    let skew = if phases == 16 { 7 } else { 0 };
    phases * i + (phase + skew * i) % phases
}

/// Whether voxel (i, j, k) of the read-back slicemap is filled; voxels outside the grid are
/// empty, as the shader reads them.
fn filled(bits: &SlicemapBits, slices: u32, v: [i64; 3]) -> bool {
    let (w, h) = bits.columns;
    let inside = v[0] >= 0
        && v[1] >= 0
        && v[2] >= 0
        && v[0] < w as i64
        && v[1] < h as i64
        && v[2] < slices as i64;
    inside && bits.get(v[0] as u32, v[1] as u32, v[2] as u32)
}

/// The cosine estimator at point `p` (voxels, grid axes) with unit normal `n` (grid axes), for
/// R of `radius` voxels, over a grid of `slices` slices, before the resolve: the `directions`
/// of `phase` (of `phases` interleaved subsets: 16, as the AO pass marches them at full
/// resolution), their AO and the sum of the unblocked ones (the bent normal before
/// normalization).
#[allow(clippy::too_many_arguments)]
pub fn cosine_ao(
    bits: &SlicemapBits,
    slices: u32,
    p: Vec3,
    n: Vec3,
    radius: f32,
    directions: u32,
    phase: u32,
    phases: u32,
) -> (f32, Vec3) {
    let (t, b) = tangent_frame(n);
    let extent = n.x.abs() + n.y.abs() + n.z.abs();
    let o = p + (0.5 * extent + 1.0 / 256.0) * n;
    // A filled voxel blocks when its centre lies more than the voxel's extent along n (and
    // 1/256 voxel) above p's tangent plane.
    let blocks = |v: Vec3| n.dot(v + Vec3::splat(0.5) - p) > extent + 1.0 / 256.0;
    let steps = Estimator::cosine_steps(radius);
    let step_length = 2.0 * radius / steps as f32;
    let mut visible = 0;
    let mut bent = Vec3::ZERO;
    for k in 0..directions {
        let d = cosine_direction(
            cosine_index(k, phase % phases, phases),
            directions * phases,
            t,
            b,
            n,
        );
        let step = d * step_length;
        let mut q = o;
        let blocked = (0..steps).any(|_| {
            q += step;
            let v = q.floor();
            filled(bits, slices, [v.x as i64, v.y as i64, v.z as i64]) && blocks(v)
        });
        if !blocked {
            visible += 1;
            bent += d;
        }
    }
    (visible as f32 / directions as f32, bent)
}
