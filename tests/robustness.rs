//! Stiff and extreme cases: open meshes, broken meshes, thin and border geometry, far and small
//! scenes, odd normals, cameras and image shapes. On lavapipe under validation.

mod common;

use common::{
    camera_of, compare_with_cpu, open_quad, pixel_rays, rotated, scene, validated, Comparison,
};
use glam::DVec3;
use slicemap_ao::tooling::scene::{cuboid, Object, Scene};
use slicemap_ao::tooling::{Camera, Settings, SlicemapAo};
use slicemap_ao::SliceGrid;
use std::path::PathBuf;

/// A flat open quad: y = `y`, x and z in [-half, half].
fn quad(name: &str, y: f64, half: f64) -> Object {
    open_quad(
        name,
        [
            DVec3::new(-half, y, -half),
            DVec3::new(half, y, -half),
            DVec3::new(half, y, half),
            DVec3::new(-half, y, half),
        ],
    )
}

/// Voxel coordinates (u, v, w) of a world point.
fn to_voxel(grid: &SliceGrid, p: DVec3) -> DVec3 {
    grid.voxel_from_world().transform_point3(p)
}

/// No holes: for points spread over every triangle of `o`, the voxel containing the point is
/// set on the GPU (points within 0.01 voxel of a voxel boundary are skipped: either side is
/// right). Returns the number of points checked.
fn assert_surface_covered(name: &str, c: &Comparison, o: &Object) -> usize {
    let g = &c.grid;
    let (w, h) = g.raster();
    let mut checked = 0;
    let steps = 24;
    for t in 0..o.triangles.len() {
        let [a, b, d] = o.triangle(t);
        for i in 0..=steps {
            for j in 0..=steps - i {
                let (s, r) = (i as f64 / steps as f64, j as f64 / steps as f64);
                let p = to_voxel(g, a + (b - a) * s + (d - a) * r);
                let f = p - p.floor();
                if f.min_element() < 0.01 || f.max_element() > 0.99 {
                    continue;
                }
                let (i, j, k) = (p.x as u32, p.y as u32, p.z as u32);
                let idx = ((k * h + j) * w + i) as usize;
                assert!(c.gpu[idx], "{name}: hole at voxel ({i}, {j}, {k})");
                checked += 1;
            }
        }
    }
    checked
}

fn assert_matches_cpu(name: &str, c: &Comparison) {
    eprintln!(
        "{name}: filled {} ambiguous {} mismatches {}",
        c.filled, c.ambiguous, c.mismatches
    );
    assert_eq!(c.mismatches, 0, "{name}: GPU and CPU voxelizers differ");
    assert!(c.filled > 0, "{name}: nothing voxelized");
}

/// Voxels set per column, at most, and the number of columns with any.
fn column_counts(c: &Comparison) -> (usize, usize) {
    let (w, h) = c.grid.raster();
    let slices = c.grid.slices();
    let (mut most, mut columns) = (0, 0);
    for j in 0..h {
        for i in 0..w {
            let n = (0..slices)
                .filter(|&k| c.gpu[((k * h + j) * w + i) as usize])
                .count();
            most = most.max(n);
            columns += (n > 0) as usize;
        }
    }
    (most, columns)
}

/// A small open triangle above and beside the quads of these tests. A lone flat plane always
/// lies exactly on a slice boundary (the grid pads it by R = K voxels on both sides), where
/// either neighbour is right; the marker stretches the grid so that the plane does not.
fn marker() -> Object {
    Object {
        name: "marker".into(),
        positions: vec![
            DVec3::new(2.3, 0.6, 0.0),
            DVec3::new(2.4, 0.6, 0.0),
            DVec3::new(2.3, 0.6, 0.1),
        ],
        normals: None,
        triangles: vec![[0, 1, 2]],
    }
}

#[test]
fn a_lone_open_plane_is_one_voxel_thick_and_does_not_flood() {
    let plane = quad("ground", 0.03, 2.0);
    let s = scene(vec![plane, marker()], 0.2);
    assert_eq!(s.surfaces(), vec![true, true]);
    let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.2));
    assert_matches_cpu("open plane", &c);
    let (most, columns) = column_counts(&c);
    // XOR fill would set everything behind the plane: here each column has one voxel.
    assert_eq!(most, 1, "a flat plane sets one voxel per column");
    // The plane spans 4 / 0.05 = 80 voxels each way, on a grid centred on it: 80 x 80 columns
    // (its edges fall on column boundaries, which the closed squares of both sides meet).
    let v = c.grid.voxel;
    let n = (4.0 / v).round() as usize;
    // The marker, 2 x 2 voxels, touches at most 4 x 4 columns.
    assert!(
        (n * n..=(n + 2) * (n + 2) + 16).contains(&columns),
        "{columns} columns set, the plane covers {n} x {n}"
    );
    assert!(c.ambiguous < c.filled / 10, "off slice boundaries");
    assert_surface_covered("open plane", &c, &s.objects[0]);
}

#[test]
fn steep_and_edge_on_open_surfaces_leave_no_holes() {
    // A box without its lid (10 of 12 triangles), rotated, and an edge-on wall: a vertical quad
    // over a floor-sized plane, so that the depth axis is y and the wall covers no column
    // centre along its thickness.
    let open_box = rotated(
        Object {
            triangles: cuboid("open box", DVec3::ZERO, DVec3::new(1.3, 0.8, 1.1)).triangles[..10]
                .to_vec(),
            ..cuboid("open box", DVec3::ZERO, DVec3::new(1.3, 0.8, 1.1))
        },
        DVec3::new(0.3, 1.0, 0.6),
        0.8,
    );
    let wall = open_quad(
        "edge-on wall",
        [
            DVec3::new(-1.0, 0.1, 0.537),
            DVec3::new(1.0, 0.1, 0.537),
            DVec3::new(1.0, 0.9, 0.537),
            DVec3::new(-1.0, 0.9, 0.537),
        ],
    );
    // Not at y = 0: that would put the ground on a slice boundary (see `marker`).
    let ground = quad("ground", -0.013, 2.0);
    for (name, objects) in [
        ("open box", vec![open_box.clone()]),
        ("edge-on wall", vec![wall.clone(), ground]),
    ] {
        let s = scene(objects, 0.15);
        assert!(s.surfaces().iter().all(|&x| x), "{name}: open meshes");
        let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.15));
        assert_matches_cpu(name, &c);
        if name == "edge-on wall" {
            assert_eq!(c.grid.depth_axis, 1);
        }
        let checked = assert_surface_covered(name, &c, &s.objects[0]);
        assert!(checked > 500, "{name}: only {checked} points checked");
    }
}

#[test]
fn broken_closed_meshes_fill_like_the_clean_box() {
    let clean = cuboid(
        "box",
        DVec3::new(0.03, 0.11, -0.07),
        DVec3::new(1.53, 0.86, 1.18),
    );
    // A T-junction: triangle (0, 4, 6) of the -x face split at the middle of its edge 0-6.
    let mut t_junction = clean.clone();
    let m = t_junction.positions.len() as u32;
    let mid = (t_junction.positions[0] + t_junction.positions[6]) * 0.5;
    t_junction.positions.push(mid);
    let t = t_junction
        .triangles
        .iter()
        .position(|t| *t == [0, 4, 6])
        .unwrap();
    t_junction.triangles.swap_remove(t);
    t_junction.triangles.extend([[0, 4, m], [m, 4, 6]]);
    // Degenerate triangles: a point, a repeated edge, a collinear sliver along an edge.
    let mut degenerate = clean.clone();
    degenerate
        .triangles
        .extend([[3, 3, 3], [1, 5, 1], [0, m, 6]]);
    degenerate.positions.push(mid);
    // A face present three times: its crossings count once for parity, and its edges are
    // shared by four triangles (even): closed, as it should be.
    let mut twice_duplicated = clean.clone();
    let extra = [twice_duplicated.triangles[0], twice_duplicated.triangles[0]];
    twice_duplicated.triangles.extend(extra);
    let reference = validated(|ctx| compare_with_cpu(ctx, &scene(vec![clean.clone()], 0.23), 0.23));
    for o in [t_junction, degenerate, twice_duplicated] {
        assert!(o.is_closed(), "{}: still closed", o.name);
        let s = scene(vec![o], 0.23);
        let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.23));
        assert_matches_cpu("broken box", &c);
        assert_eq!(c.grid, reference.grid);
        let differing = c
            .gpu
            .iter()
            .zip(&reference.gpu)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 0, "fills differently from the clean box");
    }
}

#[test]
fn a_duplicated_face_makes_a_surface_that_does_not_flood() {
    // One face written twice: its crossings are odd, XOR would flood the columns behind it.
    let mut o = cuboid(
        "box",
        DVec3::new(0.03, 0.11, -0.07),
        DVec3::new(1.53, 0.86, 1.18),
    );
    o.triangles.push(o.triangles[4]);
    let b = o.bounds();
    assert!(!o.is_closed());
    let s = scene(vec![o], 0.23);
    let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.23));
    assert_matches_cpu("duplicated face", &c);
    // Every set voxel touches the box: nothing floods into the padding.
    let g = c.grid;
    let (lo, hi) = (to_voxel(&g, b.min), to_voxel(&g, b.max));
    // Closed squares: a face within rounding of a column boundary touches both columns.
    let (lo, hi) = ((lo.min(hi) - 0.01).floor(), (lo.max(hi) + 0.01).floor());
    let (w, h) = g.raster();
    for (idx, _) in c.gpu.iter().enumerate().filter(|(_, set)| **set) {
        let idx = idx as u32;
        let p = DVec3::new(
            (idx % w) as f64,
            (idx / w % h) as f64,
            (idx / (w * h)) as f64,
        );
        assert!(
            p.cmpge(lo).all() && p.cmple(hi).all(),
            "voxel {p} outside the box"
        );
    }
    assert_surface_covered("duplicated face", &c, &s.objects[0]);
}

#[test]
fn a_double_sided_sheet_is_drawn_as_a_surface() {
    let mut sheet = quad("sheet", 0.03, 1.013);
    sheet.triangles.extend([[0, 2, 1], [0, 3, 2]]);
    let s = scene(vec![sheet, marker()], 0.2);
    assert!(s.surfaces()[0], "XOR would cancel it to nothing");
    let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.2));
    assert_matches_cpu("sheet", &c);
    assert!(c.ambiguous < c.filled / 10, "off slice boundaries");
    assert_eq!(column_counts(&c).0, 1);
    assert_surface_covered("sheet", &c, &s.objects[0]);
}

#[test]
fn a_plate_a_quarter_voxel_thick_is_kept() {
    // Voxel 0.05; the plate spans y in [0.0125, 0.025], which holds no slice centre of a grid
    // whose slice boundaries fall at multiples of 0.05 from the padding: parity fill would set
    // nothing. Solids thinner than a voxel are voxelized as their thickened mid-surface, which
    // keeps about their volume (tests/thin.rs checks it at 1/8 to 2 voxels).
    let plate = rotated(
        cuboid(
            "plate",
            DVec3::new(-1.0, 0.0125, -1.0),
            DVec3::new(1.0, 0.025, 1.0),
        ),
        DVec3::new(0.2, 0.0, 1.0),
        0.3,
    );
    assert!(plate.is_closed());
    let s = scene(vec![plate], 0.2);
    let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.2));
    assert!(s.objects[0].signed_thickness().abs() < c.grid.voxel);
    assert_matches_cpu("thin plate", &c);
    let volume = 2.0 * 2.0 * 0.0125 / 0.05f64.powi(3);
    let set = c.gpu.iter().filter(|b| **b).count() as f64;
    assert!(
        set > 0.75 * volume && set < 1.5 * volume,
        "{set} voxels for a volume of {volume} voxels"
    );
}

#[test]
fn geometry_on_slice_centres_and_on_the_scene_border_matches_cpu() {
    // Fit the grid to a frame of two small cubes at the scene's corners (on its border: the
    // grid pads it by exactly R, K voxels, plus under a voxel of rounding), then put a box
    // whose faces lie exactly on slice centres (and column centres) inside: the scene's box
    // does not change.
    let (r, k) = (0.2, 4.0);
    let corner_a = cuboid("a", DVec3::splat(-1.0), DVec3::splat(-0.8));
    let corner_b = cuboid("b", DVec3::splat(0.8), DVec3::splat(1.0));
    let frame = scene(vec![corner_a.clone(), corner_b.clone()], r);
    let g = SliceGrid::fit(&frame.bounds(), r, k, Default::default()).unwrap();
    let frame_only = validated(|ctx| compare_with_cpu(ctx, &frame, r));
    let centre = |i: f64| DVec3::splat(i + 0.5) * g.voxel + g.origin;
    let boxed = cuboid("on centres", centre(10.0), centre(22.0));
    let s = scene(vec![corner_a, corner_b, boxed], r);
    let c = validated(|ctx| compare_with_cpu(ctx, &s, r));
    assert_eq!(c.grid, g);
    assert_matches_cpu("on slice centres", &c);
    // The border cubes fill up to the padding and not into it: every set voxel is at least
    // K - 1 voxels (the padding, less a voxel of rounding) from the grid's faces.
    let (w, h) = g.raster();
    let n = [w, h, g.slices()];
    let pad = k as u32 - 1;
    let mut touching = [false; 3];
    for (idx, _) in c.gpu.iter().enumerate().filter(|(_, set)| **set) {
        let idx = idx as u32;
        let p = [idx % w, idx / w % h, idx / (w * h)];
        for a in 0..3 {
            assert!(
                p[a] >= pad && p[a] < n[a] - pad,
                "voxel {p:?} in the padding"
            );
            touching[a] |= p[a] <= pad + 1;
        }
    }
    assert_eq!(touching, [true; 3], "the border cubes reach the padding");
    // The box is 12 voxels wide, its faces on centres: 12 or 13 voxels each way, depending on
    // how the ties round (ambiguous), never fewer or more, on the CPU and on the GPU.
    let count = |v: &[bool]| v.iter().filter(|&&x| x).count();
    for (side, all, frame) in [
        ("cpu", c.filled, frame_only.filled),
        ("gpu", count(&c.gpu), count(&frame_only.gpu)),
    ] {
        let box_voxels = all - frame;
        eprintln!("{side}: {box_voxels} voxels for a 12-voxel box on centres");
        assert!(
            (12usize.pow(3)..=13usize.pow(3)).contains(&box_voxels),
            "{side}: {box_voxels} voxels for a 12-voxel box on centres"
        );
    }
}

/// Renders `scene` from `camera` at `width` x `height` under validation.
fn render(scene: &Scene, camera: &Camera, width: u32, height: u32) -> Vec<f32> {
    validated(|ctx| {
        let settings = Settings {
            radius: scene.defaults.radius,
            voxels_per_radius: 4.0,
            width,
            height,
        };
        let mut r = SlicemapAo::new(ctx, scene, settings).expect("renderer");
        r.render(camera).expect("render").0
    })
}

/// Fraction of the tangent sphere in the cap of height h (both in voxels).
fn cap_fraction(h: f64, r: f64) -> f64 {
    h * h * (3.0 * r - h) / (4.0 * r * r * r)
}

#[test]
fn an_open_floor_reads_as_open() {
    // A surface voxel may stick out of the floor by up to a whole voxel; the sphere is lifted by
    // half a voxel (and 1/256), so it may lose at most a cap of height 0.5 - 1/256 voxel (1.1%
    // of the sphere at K = 4), plus the column sum's quadrature error (0.001 allowed; measured
    // 0.0002 beyond the cap). Seen
    // from above and from below, with a closed box standing on it that must not change the
    // floor's AO away from the box.
    let floor = quad("open floor", 0.0, 3.0);
    let block = cuboid(
        "block",
        DVec3::new(-0.5, 0.0, -0.5),
        DVec3::new(0.5, 0.7, 0.5),
    );
    let r = 0.3;
    let bound = 1.0 - cap_fraction(0.5 - 1.0 / 256.0, 4.0) - 0.001;
    for (name, objects) in [
        ("alone", vec![floor.clone()]),
        ("with a block", vec![floor.clone(), block]),
    ] {
        let s = scene(objects, r);
        for eye_y in [4.0, -4.0] {
            let camera = Camera {
                eye: DVec3::new(0.3, eye_y, 0.2),
                target: DVec3::ZERO,
                up: DVec3::Z,
                fovy_degrees: 60.0,
                ortho_height: None,
            };
            let (ao, rays) = validated(|ctx| {
                let settings = Settings {
                    radius: r,
                    voxels_per_radius: 4.0,
                    width: 48,
                    height: 48,
                };
                let mut rr = SlicemapAo::new(ctx, &s, settings).expect("renderer");
                (rr.render(&camera).unwrap().0, pixel_rays(&rr, &camera))
            });
            let mut worst = 1.0f64;
            let mut pixels = 0;
            for (a, (o, d)) in ao.iter().zip(&rays) {
                let hit = *o + *d * (-o.y / d.y);
                // Away from the block: farther than R plus a voxel from its footprint.
                let away = hit.x.abs().max(hit.z.abs()) > 0.5 + r * 1.25;
                if hit.x.abs().max(hit.z.abs()) < 2.5 && away {
                    worst = worst.min(*a as f64);
                    pixels += 1;
                }
            }
            eprintln!("open floor {name}, eye y {eye_y}: worst {worst:.5} over {pixels} pixels, bound {bound:.5}");
            assert!(pixels > 1000, "{pixels}");
            assert!(worst >= bound, "{name}: floor AO {worst} under {bound}");
        }
    }
}

#[test]
fn far_and_small_scenes_give_the_same_image() {
    let base = Scene::builtin("default").unwrap();
    let size = 48;
    let reference = render(&base, &camera_of(&base), size, size);
    for (offset, scale) in [
        (DVec3::splat(1e5), 1.0),
        (DVec3::ZERO, 1e-4),
        (DVec3::ZERO, 1e4),
        (DVec3::new(1e5, -3e4, 7e4), 1e-4),
    ] {
        let s = base.transformed(offset, scale);
        let ao = render(&s, &camera_of(&s), size, size);
        let diffs: Vec<f64> = ao
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs() as f64)
            .collect();
        let max = diffs.iter().cloned().fold(0.0, f64::max);
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let changed = diffs.iter().filter(|&&d| d > 1e-3).count();
        eprintln!(
            "offset {offset}, scale {scale}: max {max:.5}, mean {mean:.6}, pixels over 1e-3: {changed}"
        );
        assert!(
            max <= FAR_SMALL_MAX,
            "offset {offset}, scale {scale}: max {max}"
        );
        assert!(
            mean <= FAR_SMALL_MEAN,
            "offset {offset}, scale {scale}: mean {mean}"
        );
    }
}

/// Far and small, tolerances: every matrix is composed in f64 (the inverse camera as the
/// product of the two inverses), positions stay relative to each object and the grid, and
/// the grid's voxel counts snap over f64 rounding, so what remains is f32 rounding in the
/// shaders: a few R16 steps (1.5e-5 each). Measured: max 5e-5, mean under 1e-6.
const FAR_SMALL_MAX: f64 = 2e-3;
const FAR_SMALL_MEAN: f64 = 1e-5;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slicemap-ao-robust-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// OBJ text of `objects`, with the `vn` lines `normals`; corner c of triangle t of object o
/// takes normal `normal_of(o, t, c)` (1-based, as in the file), or none.
fn obj_text(
    objects: &[Object],
    normals: &[&str],
    normal_of: impl Fn(usize, usize, usize) -> Option<usize>,
) -> String {
    let mut text: String = normals.iter().map(|n| format!("vn {n}\n")).collect();
    let mut base = 1;
    for (oi, o) in objects.iter().enumerate() {
        text += &format!("o {}\n", o.name);
        for p in &o.positions {
            text += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
        for (t, tri) in o.triangles.iter().enumerate() {
            text += "f";
            for (c, i) in tri.iter().enumerate() {
                text += &match normal_of(oi, t, c) {
                    Some(n) => format!(" {}//{n}", i + base),
                    None => format!(" {}", i + base),
                };
            }
            text += "\n";
        }
        base += o.positions.len() as u32;
    }
    text
}

/// An OBJ floor with a box on it, every corner with normal `normal` when given.
fn box_obj(normal: Option<&str>) -> String {
    let objects = [
        cuboid(
            "floor",
            DVec3::new(-1.5, -0.3, -1.5),
            DVec3::new(2.5, 0.0, 2.3),
        ),
        cuboid("box", DVec3::ZERO, DVec3::new(1.0, 0.6, 0.8)),
    ];
    let normals: Vec<&str> = normal.into_iter().collect();
    obj_text(&objects, &normals, |_, _, _| normal.map(|_| 1))
}

#[test]
fn zero_and_nan_normals_in_the_file_fall_back_to_face_normals() {
    let mut images = Vec::new();
    for (name, normal) in [
        ("none", None),
        ("zero", Some("0 0 0")),
        ("nan", Some("nan nan nan")),
    ] {
        let path = tmp(&format!("normals-{name}.obj"));
        std::fs::write(&path, box_obj(normal)).unwrap();
        let s = Scene::load_obj(&path).expect("loads");
        assert_eq!(s.surfaces(), vec![false, false], "{name}");
        let camera = Camera {
            eye: DVec3::new(2.5, 2.0, 3.0),
            target: DVec3::new(0.5, 0.0, 0.4),
            up: DVec3::Y,
            ortho_height: None,
            fovy_degrees: 50.0,
        };
        let mut s = s;
        s.defaults.radius = 0.3;
        images.push(render(&s, &camera, 40, 40));
    }
    assert!(images[0].iter().any(|&a| a < 0.9), "some occlusion");
    for (name, img) in ["zero", "nan"].iter().zip(&images[1..]) {
        assert_eq!(img, &images[0], "{name} normals");
    }
}

#[test]
fn vertex_normals_that_cancel_leave_no_nan() {
    // An open floor whose vertex normals alternate +y and -y: the interpolated normal passes
    // through zero inside each triangle. After turning to the camera it is +y wherever it is not
    // zero, and the face normal stands in where it is: the image is the one with face normals.
    let objects = [
        quad("floor", 0.0, 2.0),
        cuboid("block", DVec3::ZERO, DVec3::splat(0.5)),
    ];
    let floor = |normals: bool| {
        obj_text(&objects, &["0 1 0", "0 -1 0"], |o, t, c| {
            (normals && o == 0).then_some(1 + (t + c) % 2)
        })
    };
    let camera = Camera {
        eye: DVec3::new(1.5, 2.5, 2.0),
        target: DVec3::new(0.2, 0.0, 0.2),
        ortho_height: None,
        up: DVec3::Y,
        fovy_degrees: 50.0,
    };
    let mut images = Vec::new();
    for normals in [false, true] {
        let path = tmp(&format!("cancelling-{normals}.obj"));
        std::fs::write(&path, floor(normals)).unwrap();
        let mut s = Scene::load_obj(&path).expect("loads");
        assert_eq!(s.surfaces(), vec![true, false]);
        s.defaults.radius = 0.3;
        images.push(render(&s, &camera, 48, 48));
    }
    assert!(
        images[0].iter().any(|&a| a < 0.9),
        "the block occludes the floor"
    );
    let max = images[0]
        .iter()
        .zip(&images[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(max <= 1e-3, "cancelling normals change AO by {max}");
}

#[test]
fn grazing_views_keep_an_open_floor_at_one() {
    // Depth reconstruction error grows as the view grazes the surface; the 1/256-voxel lift
    // must absorb it on the solid floor of builtin:plane (exactly 1 from any view).
    let s = Scene::builtin("plane").unwrap();
    for eye_y in [0.05, 0.01] {
        let camera = Camera {
            eye: DVec3::new(-3.9, eye_y, -3.9),
            ortho_height: None,
            target: DVec3::new(4.0, 0.0, 4.0),
            up: DVec3::Y,
            fovy_degrees: 20.0,
        };
        let ao = render(&s, &camera, 64, 16);
        let worst = ao.iter().cloned().fold(1.0f32, f32::min);
        eprintln!("grazing, eye at y = {eye_y}: worst AO {worst}");
        assert_eq!(worst, 1.0, "grazing view at eye y {eye_y}");
    }
}

#[test]
fn the_centre_ray_is_shaded_alike_at_any_fovy_and_image_shape() {
    // Odd sizes put a pixel centre on the view axis, whose ray hits the floor at the target:
    // 0.15 from the wall of builtin:wall, where AO is well below 1. Its AO must not depend on
    // the field of view (0.01 to 179 degrees) or the image's shape (1x1 to 255x3).
    let s = Scene::builtin("wall").unwrap();
    let mut values = Vec::new();
    for fovy in [45.0, 0.01, 179.0] {
        for (w, h) in [(33, 33), (1, 1), (63, 1), (1, 63), (255, 3)] {
            let camera = Camera {
                ortho_height: None,
                eye: DVec3::new(-1.6, 2.5, 0.7),
                target: DVec3::new(-0.15, 0.0, 0.0),
                up: DVec3::Y,
                fovy_degrees: fovy,
            };
            let ao = render(&s, &camera, w, h);
            assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
            let centre = ao[(h / 2 * w + w / 2) as usize];
            values.push(((fovy, w, h), centre));
        }
    }
    let (_, first) = values[0];
    eprintln!("centre-ray AO: {values:?}");
    assert!(first < 0.95, "the target must be occluded: {first}");
    for (case, v) in &values {
        assert!(
            // A few R16 steps (1.5e-5 each): measured one step at most.
            (v - first).abs() <= 1e-4,
            "{case:?}: centre AO {v} against {first}"
        );
    }
}

#[test]
fn radius_far_smaller_and_far_larger_than_the_scene() {
    let s = Scene::builtin("wall").unwrap();
    let camera = camera_of(&s);
    // Small: R = 0.05 in an 8-unit scene. Floor points farther than R and a voxel from the wall
    // are unoccluded (AO exactly 1), points within R / 2 are clearly occluded.
    let mut small = s.clone();
    small.defaults.radius = 0.05;
    let (ao, rays) = validated(|ctx| {
        let settings = Settings {
            radius: 0.05,
            voxels_per_radius: 4.0,
            width: 64,
            height: 64,
        };
        let mut r = SlicemapAo::new(ctx, &small, settings).expect("renderer");
        (r.render(&camera).unwrap().0, pixel_rays(&r, &camera))
    });
    let (mut far, mut near) = (1.0f32, 0.0f32);
    for (a, (o, d)) in ao.iter().zip(&rays) {
        let hit = *o + *d * (-o.y / d.y);
        let dist = -hit.x; // the wall's face is x = 0
        if dist > 0.05 * 1.3 && hit.x > -3.9 && hit.z.abs() < 3.9 {
            far = far.min(*a);
        }
        if dist > 0.0 && dist < 0.025 && hit.z.abs() < 3.9 {
            near = near.max(*a);
        }
    }
    eprintln!("R = 0.05: floor far from the wall min {far}, near it max {near}");
    assert_eq!(far, 1.0);
    assert!(near < 0.95, "near the wall: {near}");

    // Large: R = 50 around an 8-unit scene: the whole scene is a few voxels, and the tangent
    // sphere (268 voxels) can lose at most the voxels the scene's box touches.
    let mut large = s.clone();
    large.defaults.radius = 50.0;
    let ao = render(&large, &camera, 32, 32);
    let g = SliceGrid::fit(&s.bounds(), 50.0, 4.0, Default::default()).unwrap();
    let e = (s.bounds().max - s.bounds().min) / g.voxel;
    let touched = (e.x.ceil() + 1.0) * (e.y.ceil() + 1.0) * (e.z.ceil() + 1.0);
    let bound = 1.0 - touched / (4.0 / 3.0 * std::f64::consts::PI * 64.0);
    let worst = ao.iter().cloned().fold(1.0f32, f32::min);
    eprintln!("R = 50: worst {worst}, bound {bound}");
    assert!(worst as f64 >= bound && worst.is_finite());
}

#[test]
fn the_cli_names_the_objects_it_treats_as_surfaces() {
    let path = tmp("open.obj");
    let mut text = box_obj(None);
    text += "o awning\nv -1 1 -1\nv 1 1 -1\nv 1 1.2 1\nf 101 102 103\n";
    // The awning's vertices are numbered after the two boxes' 16.
    let text = text.replace("f 101 102 103", "f 17 18 19");
    std::fs::write(&path, text).unwrap();
    let out = tmp("open.png");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_slicemap-ao"))
        .args([
            "render", "--size", "16x16", "--frames", "1", "--radius", "0.3",
        ])
        .arg("--scene")
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let line = stdout
        .lines()
        .find(|l| l.contains("surface"))
        .unwrap_or_else(|| panic!("no line about surfaces in:\n{stdout}"));
    assert!(line.contains("awning"), "{line}");
    assert!(!line.contains("floor") && !line.contains("box"), "{line}");
}

#[test]
fn surfaces_beside_overlap_layers_match_cpu() {
    // The built-in scene needs three overlap layers (merged by OR after layer 0's rendering,
    // which ORs in the surfaces last): an open awning crossing the box and the wedge block.
    let mut s = Scene::builtin("default").unwrap();
    s.objects.push(open_quad(
        "awning",
        [
            DVec3::new(0.2, 0.5, -1.8),
            DVec3::new(2.7, 0.5, -1.8),
            DVec3::new(2.7, 1.9, 0.7),
            DVec3::new(0.2, 1.9, 0.7),
        ],
    ));
    assert!(s.overlap_layers().iter().max() > Some(&0));
    let c = validated(|ctx| compare_with_cpu(ctx, &s, 0.5));
    assert_matches_cpu("default with an awning", &c);
    let awning = s.objects.last().unwrap().clone();
    assert!(assert_surface_covered("awning", &c, &awning) > 200);
}
