//! A closed solid's thickness, as the thin-solid rule uses it: the area-weighted
//! median, over its faces, of the distance from the face's centroid straight inward to the
//! mesh's next face.
//!
//! Why not 2 |V| / A, the mean thickness: a plate's rim counts in A, so a plate 0.7 wide and
//! 0.1 thick reads 0.076 (a quarter of its volume lost when voxelized as a thin solid), and a
//! cube of edge a reads a / 3. The median inward distance reads a plate's thickness however
//! wide its rim, a cube's edge, a thin shell's wall, and a box with a thin fin as the box.

use glam::{DVec3, Vec3A};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// `p` as an obvhs f32 point relative to `origin` (so that f32 keeps precision far from the
/// world's origin).
pub(crate) fn bvh_point(p: DVec3, origin: DVec3) -> Vec3A {
    Vec3A::from((p - origin).as_vec3())
}

/// `triangles` as obvhs's f32 triangles, relative to `origin` (see [`bvh_point`]).
pub(crate) fn bvh_triangles(triangles: &[[DVec3; 3]], origin: DVec3) -> Vec<Triangle> {
    triangles
        .iter()
        .map(|c| Triangle {
            v0: bvh_point(c[0], origin),
            v1: bvh_point(c[1], origin),
            v2: bvh_point(c[2], origin),
        })
        .collect()
}

/// `direction` as an obvhs ray direction. Plus zero: obvhs 0.4's traversal reads a negative
/// zero component as a negative direction and misses (a ray straight down along -y, its x and z
/// -0.0, found nothing in a box it starts above).
pub(crate) fn bvh_direction(direction: DVec3) -> Vec3A {
    Vec3A::from(direction.as_vec3()) + Vec3A::ZERO
}

/// The area-weighted median inward distance of the closed mesh `triangles` (world corners),
/// positive; "inward" is against the counter-clockwise normal when `counter_clockwise` (the
/// mesh's signed volume is positive), along it otherwise. `None` when no face's inward ray
/// meets another face (an open or degenerate mesh).
pub fn median_inward_distance(triangles: &[[DVec3; 3]], counter_clockwise: bool) -> Option<f64> {
    // f32 in the BVH: corners relative to one of them keep their precision far from the origin.
    let origin = triangles.first()?[0];
    let tris = bvh_triangles(triangles, origin);
    // No ray needs to go further than across the mesh's box.
    let (lo, hi) = triangles.iter().flatten().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let reach = (2.0 * (hi - lo).length()) as f32;
    let bvh = build_cwbvh_from_tris(
        &tris,
        BvhBuildParams::fast_build(),
        &mut Duration::default(),
    );
    // (distance, face area)
    let mut samples: Vec<(f64, f64)> = Vec::with_capacity(triangles.len());
    for (index, [a, b, c]) in triangles.iter().enumerate() {
        let normal = (*b - *a).cross(*c - *a);
        let area = normal.length() / 2.0;
        if area == 0.0 {
            continue;
        }
        let inward = if counter_clockwise { -normal } else { normal } / (2.0 * area);
        let centroid = (*a + *b + *c) / 3.0;
        let ray = Ray::new(
            bvh_point(centroid, origin),
            bvh_direction(inward),
            0.0,
            reach,
        );
        let mut hit = RayHit::none();
        // The face itself is skipped by index, not by a minimum distance: a plate's far side
        // may be closer than any tolerance that would.
        let own = |r: &Ray, id: usize| {
            let tri = bvh.primitive_indices[id] as usize;
            if tri == index {
                f32::INFINITY
            } else {
                tris[tri].intersect(r)
            }
        };
        if bvh.ray_traverse(ray, &mut hit, own) && hit.t > 0.0 {
            samples.push((hit.t as f64, area));
        }
    }
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(|x, y| x.0.total_cmp(&y.0));
    let half = samples.iter().map(|s| s.1).sum::<f64>() / 2.0;
    let mut below = 0.0;
    samples
        .iter()
        .find(|s| {
            below += s.1;
            below >= half
        })
        .map(|s| s.0)
}

#[cfg(test)]
mod tests {
    use crate::tooling::scene::{cuboid, Object};
    use glam::DVec3;

    fn turned(o: Object) -> Object {
        o.rotated(DVec3::new(0.3, 1.0, 0.2), 0.7)
    }

    #[test]
    fn a_plate_reads_its_thickness_however_wide_its_rim() {
        for (size, t) in [(0.7, 0.1), (0.7, 0.025), (5.0, 0.001)] {
            let plate = cuboid("plate", DVec3::ZERO, DVec3::new(size, t, 0.6 * size));
            // 2 V / A, for contrast: the rim counts.
            let mean = 2.0 * size * t * 0.6 * size / (2.0 * 0.6 * size * size + 3.2 * size * t);
            for o in [plate.clone(), turned(plate)] {
                let got = o.signed_thickness();
                assert!(
                    (got - t).abs() < 1e-5 * t.max(1.0),
                    "{got} for {t} (2V/A {mean})"
                );
            }
        }
    }

    #[test]
    fn a_cube_reads_its_edge_and_a_mirrored_one_is_negative() {
        let cube = turned(cuboid("cube", DVec3::ZERO, DVec3::splat(0.3)));
        assert!((cube.signed_thickness() - 0.3).abs() < 1e-5);
        let mut mirrored = cube.clone();
        mirrored.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert!((mirrored.signed_thickness() + 0.3).abs() < 1e-5);
    }

    #[test]
    fn a_box_with_a_thin_fin_reads_as_the_box() {
        let mut o = cuboid("box", DVec3::ZERO, DVec3::splat(1.0));
        let fin = cuboid(
            "fin",
            DVec3::new(1.0, 0.0, 0.45),
            DVec3::new(1.5, 1.0, 0.47),
        );
        let base = o.positions.len() as u32;
        o.positions.extend(fin.positions);
        o.triangles
            .extend(fin.triangles.iter().map(|t| t.map(|i| i + base)));
        let t = o.signed_thickness();
        assert!((t - 1.0).abs() < 1e-5, "{t}");
    }
}
