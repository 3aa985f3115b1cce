//! `builtin:city2km`: an open world, a 2 km x 2 km city of closed cuboids at R = 0.5.
//!
//! A ground slab (top face at y = 0), a regular grid of 20 x 20 blocks separated by streets,
//! each block a kerbed sidewalk with a few buildings 4 to 60 units tall on it, and rubble (boxes
//! and parked cars) on the streets, with a hand-placed group just in front of the street-level
//! camera so that creases exist within 20 R of the eye. Everything comes from a fixed
//! integer hash: the scene is the same on every run and machine.
//!
//! Objects stay few (one per block, one per street segment, about 1,250) by merging the cuboids
//! of a block, and those of a street segment, into one object: they never overlap (buildings
//! are separated by alleys, rubble boxes by slots along the street), so XOR parity fills each
//! merged object right. A building stands on its sidewalk (face to face, as `builtin:default`'s
//! box on its floor); different objects only touch (buildings, rubble and sidewalks rest on the
//! ground), so the scene has one overlap layer.

use super::{cuboid, Object, SceneDefaults};
use glam::DVec3;

/// Half the ground's side: the ground covers x and z in [-GROUND_HALF, GROUND_HALF].
pub const GROUND_HALF: f64 = 1000.0;
/// The ground slab's thickness below y = 0.
pub const GROUND_THICKNESS: f64 = 3.0;
/// Blocks along x and along z.
pub const BLOCKS: usize = 20;
/// A block's side (its sidewalk's outer edge), in x and z.
pub const BLOCK_SIZE: f64 = 80.0;
/// A street's width between the kerbs.
pub const STREET_WIDTH: f64 = 16.0;
/// Street centre lines (along x and along z alike) lie at `(k - BLOCKS / 2) * PITCH` for k in
/// 0..=BLOCKS: the middle street runs through the origin.
pub const PITCH: f64 = BLOCK_SIZE + STREET_WIDTH;
/// The sidewalks' (kerbs') height above the street.
pub const KERB_HEIGHT: f64 = 0.15;
/// The sidewalk's width between the kerb and the building line.
const SIDEWALK: f64 = 3.0;
/// The gap between neighbouring buildings of a block.
const ALLEY: f64 = 3.0;
/// Building heights above the sidewalk.
const HEIGHT_RANGE: [f64; 2] = [4.0, 60.0];
/// Rubble slots per street segment (between two crossings), one box at most in each.
const SLOTS: usize = 4;

/// Height of the street-level eye above the street.
pub const EYE_HEIGHT: f64 = 1.7;

/// The default view: at eye height in the middle of the street through x = 0, halfway along
/// a block, looking down the street (-z) to the horizon 1 km away, 2 degrees below it so that
/// the rubble in front of the eye is in view.
pub const STREET_VIEW: SceneDefaults = SceneDefaults {
    eye: DVec3::new(0.0, EYE_HEIGHT, 0.5 * PITCH),
    target: DVec3::new(0.0, EYE_HEIGHT - 3.492, 0.5 * PITCH - 100.0),
    up: DVec3::Y,
    fovy_degrees: 60.0,
    radius: 0.5,
};

/// The second view: from 40 units up above the same spot, over most roofs, looking down the
/// same street at about 11 degrees below the horizon (the nearest ground seen is about 45
/// units away, so nothing lies within 20 R of this eye).
pub const RAISED_VIEW: SceneDefaults = SceneDefaults {
    eye: DVec3::new(0.0, 40.0, 0.5 * PITCH),
    target: DVec3::new(0.0, 0.0, 0.5 * PITCH - 200.0),
    up: DVec3::Y,
    fovy_degrees: 60.0,
    radius: 0.5,
};

/// The street segment the street-level eye stands in: its rubble is placed by hand.
const EYE_SEGMENT: (Street, usize, usize) = (Street::AlongZ, BLOCKS / 2, BLOCKS / 2);

/// Which way a street runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Street {
    AlongX,
    AlongZ,
}

/// The centre line of street `k`.
fn street(k: usize) -> f64 {
    (k as f64 - (BLOCKS / 2) as f64) * PITCH
}

/// splitmix64: a deterministic stream of numbers in [0, 1) from a seed.
struct Rng(u64);

impl Rng {
    fn new(kind: u64, a: usize, b: usize) -> Self {
        let mut r = Rng(kind.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ ((a as u64) << 32 | b as u64));
        r.next();
        r
    }

    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Several closed meshes as one object (they must not overlap: parity fills each once).
fn merged(name: String, parts: Vec<Object>) -> Object {
    let mut object = Object {
        name,
        positions: Vec::new(),
        normals: None,
        triangles: Vec::new(),
    };
    for p in parts {
        let base = object.positions.len() as u32;
        object.positions.extend(p.positions);
        object
            .triangles
            .extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    object
}

/// Block (a, b): the sidewalk slab over the block's footprint and 1 to 9 buildings on it, on a
/// grid of lots separated by alleys, each set back a little from its lot.
fn block(a: usize, b: usize) -> Object {
    let mut rng = Rng::new(1, a, b);
    let (x0, z0) = (
        street(a) + 0.5 * STREET_WIDTH,
        street(b) + 0.5 * STREET_WIDTH,
    );
    let mut parts = vec![cuboid(
        "sidewalk",
        DVec3::new(x0, 0.0, z0),
        DVec3::new(x0 + BLOCK_SIZE, KERB_HEIGHT, z0 + BLOCK_SIZE),
    )];
    let lots = |rng: &mut Rng| 1 + (rng.next() * 3.0) as usize;
    let (nx, nz) = (lots(&mut rng), lots(&mut rng));
    let inner = BLOCK_SIZE - 2.0 * SIDEWALK;
    let (lx, lz) = (
        (inner - ALLEY * (nx - 1) as f64) / nx as f64,
        (inner - ALLEY * (nz - 1) as f64) / nz as f64,
    );
    for i in 0..nx {
        for k in 0..nz {
            let lot_x = x0 + SIDEWALK + i as f64 * (lx + ALLEY);
            let lot_z = z0 + SIDEWALK + k as f64 * (lz + ALLEY);
            let mut setback = || rng.range(0.0, 2.0);
            let (sx0, sx1, sz0, sz1) = (setback(), setback(), setback(), setback());
            // Mostly low buildings, a few towers.
            let u = rng.next();
            let height = HEIGHT_RANGE[0] + (HEIGHT_RANGE[1] - HEIGHT_RANGE[0]) * u * u;
            parts.push(cuboid(
                "building",
                DVec3::new(lot_x + sx0, KERB_HEIGHT, lot_z + sz0),
                DVec3::new(lot_x + lx - sx1, KERB_HEIGHT + height, lot_z + lz - sz1),
            ));
        }
    }
    merged(format!("block {a},{b}"), parts)
}

/// A box standing on the street at `(along, across)` in the street's own frame, `size` =
/// (along, up, across), turned by `angle` about y: the world box for a street at line
/// `line` running `dir`.
fn street_box(dir: Street, line: f64, along: f64, across: f64, size: DVec3, angle: f64) -> Object {
    let (centre, half) = match dir {
        Street::AlongZ => (
            DVec3::new(line + across, 0.0, along),
            DVec3::new(size.z, 0.0, size.x) * 0.5,
        ),
        Street::AlongX => (
            DVec3::new(along, 0.0, line + across),
            DVec3::new(size.x, 0.0, size.z) * 0.5,
        ),
    };
    let o = cuboid(
        "rubble",
        centre - half,
        centre + half + DVec3::new(0.0, size.y, 0.0),
    );
    if angle == 0.0 {
        o
    } else {
        o.rotated(DVec3::Y, angle)
    }
}

/// The rubble of the street segment along street `k` between crossings `m` and `m + 1`: in
/// each of `SLOTS` slots along it, maybe one box or a parked car, inside its slot's circle so
/// that boxes of a segment never overlap, and half a unit clear of the kerbs.
fn segment(dir: Street, k: usize, m: usize) -> Option<Object> {
    let line = street(k);
    let from = street(m) + 0.5 * STREET_WIDTH;
    if (dir, k, m) == EYE_SEGMENT {
        return Some(eye_rubble(line));
    }
    let mut rng = Rng::new(if dir == Street::AlongX { 2 } else { 3 }, k, m);
    let slot = BLOCK_SIZE / SLOTS as f64;
    let half_street = 0.5 * STREET_WIDTH - 0.5;
    let mut parts = Vec::new();
    for s in 0..SLOTS {
        if rng.next() < 0.4 {
            continue;
        }
        let car = rng.next() < 0.3;
        let (size, angle) = if car {
            (DVec3::new(4.4, 1.5, 1.8), 0.0)
        } else {
            let size = DVec3::new(
                rng.range(0.4, 3.0),
                rng.range(0.25, 1.5),
                rng.range(0.4, 2.0),
            );
            (size, rng.range(0.0, std::f64::consts::PI))
        };
        // Half the footprint's diagonal bounds the box at any angle.
        let reach = 0.5 * DVec3::new(size.x, 0.0, size.z).length();
        let along = from + (s as f64 + 0.5) * slot + rng.range(-1.0, 1.0) * (0.5 * slot - reach);
        let side = rng.range(-1.0, 1.0);
        let across = if car {
            // Parked along the kerb, on either side.
            (half_street - 0.5 * size.z).copysign(side)
        } else {
            side * (half_street - reach)
        };
        parts.push(street_box(dir, line, along, across, size, angle));
    }
    let name = match dir {
        Street::AlongX => format!("rubble x {k},{m}"),
        Street::AlongZ => format!("rubble z {k},{m}"),
    };
    (!parts.is_empty()).then(|| merged(name, parts))
}

/// The street-level eye's segment: a few boxes 4 to 12 units in front of it and a car parked
/// at the kerb, so that the image's nearest pixels hold creases (box on street).
fn eye_rubble(line: f64) -> Object {
    let z = STREET_VIEW.eye.z;
    let parts = vec![
        street_box(
            Street::AlongZ,
            line,
            z - 5.0,
            -1.6,
            DVec3::new(1.4, 0.6, 1.0),
            0.35,
        ),
        street_box(
            Street::AlongZ,
            line,
            z - 7.5,
            1.5,
            DVec3::new(0.6, 0.45, 0.6),
            0.0,
        ),
        street_box(
            Street::AlongZ,
            line,
            z - 9.0,
            -0.3,
            DVec3::new(0.8, 1.1, 2.2),
            1.1,
        ),
        street_box(
            Street::AlongZ,
            line,
            z - 12.0,
            0.5 * STREET_WIDTH - 0.5 - 0.9,
            DVec3::new(4.4, 1.5, 1.8),
            0.0,
        ),
    ];
    merged("street-view rubble".into(), parts)
}

/// Every object of `builtin:city2km`: the ground, the blocks, then the street segments' rubble.
pub(super) fn objects() -> Vec<Object> {
    let mut objects = vec![cuboid(
        "ground",
        DVec3::new(-GROUND_HALF, -GROUND_THICKNESS, -GROUND_HALF),
        DVec3::new(GROUND_HALF, 0.0, GROUND_HALF),
    )];
    for a in 0..BLOCKS {
        for b in 0..BLOCKS {
            objects.push(block(a, b));
        }
    }
    for dir in [Street::AlongX, Street::AlongZ] {
        for k in 0..=BLOCKS {
            for m in 0..BLOCKS {
                objects.extend(segment(dir, k, m));
            }
        }
    }
    objects
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tooling::reference::ao::Tracer;
    use crate::tooling::scene::Scene;

    /// The cuboids merged into an object: `cuboid` gives each 8 positions.
    fn parts(o: &Object) -> Vec<crate::bounds::Aabb> {
        o.positions
            .chunks_exact(8)
            .map(crate::bounds::Aabb::from_points)
            .collect()
    }

    #[test]
    fn the_city_is_deterministic_closed_and_as_large_as_named() {
        let a = Scene::builtin("city2km").unwrap();
        let b = Scene::builtin("city2km").unwrap();
        assert_eq!(a.objects.len(), b.objects.len());
        for (x, y) in a.objects.iter().zip(&b.objects) {
            assert_eq!(x.name, y.name);
            assert_eq!(x.positions, y.positions);
            assert_eq!(x.triangles, y.triangles);
        }
        let n = a.objects.len();
        assert!(
            (BLOCKS * BLOCKS..3000).contains(&n),
            "{n} objects: hundreds of blocks, a few thousand objects at most"
        );
        let triangles: usize = a.objects.iter().map(|o| o.triangles.len()).sum();
        assert!(triangles < 100_000, "{triangles} triangles");
        assert!(a.objects.iter().all(Object::is_closed));
        let bounds = a.bounds();
        assert!(bounds.is_valid());
        let extent = bounds.max - bounds.min;
        assert!(
            (extent.x - 2.0 * GROUND_HALF).abs() < 1e-9
                && (extent.z - 2.0 * GROUND_HALF).abs() < 1e-9,
            "{extent}"
        );
        assert_eq!(bounds.min.y, -GROUND_THICKNESS);
        let tallest = bounds.max.y - KERB_HEIGHT;
        assert!(
            tallest <= HEIGHT_RANGE[1] && tallest > 0.5 * HEIGHT_RANGE[1],
            "tallest building {tallest}"
        );
        assert_eq!(a.defaults.radius, 0.5);
    }

    #[test]
    fn no_cuboids_overlap_so_parity_fills_every_object() {
        let scene = Scene::builtin("city2km").unwrap();
        // Within an object: parity would cancel an overlap.
        for o in &scene.objects {
            let p = parts(o);
            for i in 0..p.len() {
                for j in 0..i {
                    assert!(!p[i].overlaps(&p[j]), "{}: parts {j} and {i}", o.name);
                }
            }
        }
        // Between objects: they only touch, so the module needs one overlap layer.
        assert!(scene.overlap_layers().iter().all(|&l| l == 0));
    }

    #[test]
    fn the_street_view_stands_in_a_street_and_sees_to_the_horizon() {
        let scene = Scene::builtin("city2km").unwrap();
        let tracer = Tracer::new(&scene);
        let d = scene.defaults;
        assert_eq!(d.eye, STREET_VIEW.eye);
        // Eye height above the street, and in the street's middle (x = 0 is a street line).
        let (down, _) = tracer.closest(d.eye, DVec3::NEG_Y, 100.0).unwrap();
        assert!((down - EYE_HEIGHT).abs() < 1e-4, "{down}");
        let nearest_line = (d.eye.x / PITCH).round() * PITCH;
        assert!((d.eye.x - nearest_line).abs() < 1e-9);
        // A level ray down the street meets nothing for the ground's whole length: the street
        // is clear to the horizon above the rubble.
        let along = (d.target - d.eye).with_y(0.0).normalize();
        assert!(tracer.closest(d.eye, along, 0.9 * GROUND_HALF).is_none());
        // Rubble within 20 R of the eye, in view: the creases the near error needs.
        let view = (d.target - d.eye).normalize();
        let near = scene
            .objects
            .iter()
            .find(|o| o.name == "street-view rubble")
            .unwrap();
        assert!(parts(near).iter().any(|b| {
            let to = b.centre() - d.eye;
            to.length() < 20.0 * d.radius && to.normalize().dot(view) > 0.9
        }));
        // The raised view: 40 units above the same street.
        let (down, _) = tracer
            .closest(RAISED_VIEW.eye, DVec3::NEG_Y, 100.0)
            .unwrap();
        assert!((down - 40.0).abs() < 1e-4, "{down}");
        assert!(RAISED_VIEW.camera().validate().is_ok() && STREET_VIEW.camera().validate().is_ok());
    }
}
