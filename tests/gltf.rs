//! glTF scenes: the same scene as OBJ, as a GLB and as a `.gltf` with an external buffer gives
//! the same objects and the same image.

mod common;

use common::{glb, open_quad, validated};
use glam::{DMat4, DVec3};
use serde_json::json;
use slicemap_ao::tooling::scene::Object;
use slicemap_ao::tooling::{Scene, Settings, SlicemapAo};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slicemap-ao-gltf-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// The root node: a quarter turn about y, scale 2, then a translation. Every entry is exact
/// in f32 and every product with it exact in f64, so world positions come out bit for bit
/// whichever loader computes them.
fn root_matrix() -> DMat4 {
    DMat4::from_translation(DVec3::new(1.0, 0.5, -2.0))
        * DMat4::from_cols_array(&[
            0.0, 0.0, -2.0, 0.0, //
            0.0, 2.0, 0.0, 0.0, //
            2.0, 0.0, 0.0, 0.0, //
            0.0, 0.0, 0.0, 1.0,
        ])
}

/// Child `i`'s translation under the root.
fn child_translation(i: usize) -> DVec3 {
    DVec3::new(i as f64 * 0.25, -0.5, 0.125)
}

/// An object in the child's local frame as f32, and back in the world in f64 (what both files
/// describe).
fn local_and_world(o: &Object, world_from_local: DMat4) -> (Vec<[f32; 3]>, Vec<DVec3>) {
    let local_from_world = world_from_local.inverse();
    let local: Vec<[f32; 3]> = o
        .positions
        .iter()
        .map(|p| local_from_world.transform_point3(*p).as_vec3().to_array())
        .collect();
    let world = local
        .iter()
        .map(|l| world_from_local.transform_point3(DVec3::from(l.map(f64::from))))
        .collect();
    (local, world)
}

/// builtin:default (closed solids) plus an open awning (a surface).
fn source_objects() -> Vec<Object> {
    let mut objects = Scene::builtin("default").unwrap().objects;
    objects.push(open_quad(
        "awning",
        [
            DVec3::new(-1.0, 1.5, -1.0),
            DVec3::new(1.0, 1.5, -1.0),
            DVec3::new(1.0, 1.7, 1.0),
            DVec3::new(-1.0, 1.7, 1.0),
        ],
    ));
    objects
}

/// Writes the objects as an OBJ file of world positions and as a glTF document (JSON and one
/// binary buffer: per object f32 positions then u32 indices) with a two-level node hierarchy.
fn write_files(objects: &[Object]) -> (String, serde_json::Value, Vec<u8>) {
    let mut obj = String::new();
    let mut base = 1;
    let mut bin = Vec::new();
    let (mut nodes, mut meshes, mut accessors, mut views) = (vec![], vec![], vec![], vec![]);
    let mut children = vec![];
    for (i, o) in objects.iter().enumerate() {
        let t = child_translation(i);
        let (local, world) = local_and_world(o, root_matrix() * DMat4::from_translation(t));
        obj += &format!("o {}\n", o.name);
        for p in &world {
            // Rust's shortest round-trip form: the OBJ parser gets the same f64 back.
            obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
        for tri in &o.triangles {
            let [a, b, c] = tri.map(|k| k as usize + base);
            obj += &format!("f {a} {b} {c}\n");
        }
        base += world.len();
        let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
        let offset = bin.len();
        for p in &local {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
                bin.extend_from_slice(&p[k].to_le_bytes());
            }
        }
        let index_offset = bin.len();
        for k in o.triangles.iter().flatten() {
            bin.extend_from_slice(&k.to_le_bytes());
        }
        views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": index_offset - offset}));
        views.push(json!({"buffer": 0, "byteOffset": index_offset, "byteLength": bin.len() - index_offset}));
        accessors.push(
            json!({"bufferView": 2 * i, "componentType": 5126, "count": local.len(),
            "type": "VEC3", "min": lo, "max": hi}),
        );
        accessors.push(json!({"bufferView": 2 * i + 1, "componentType": 5125,
            "count": 3 * o.triangles.len(), "type": "SCALAR"}));
        meshes.push(
            json!({"name": o.name, "primitives": [{"attributes": {"POSITION": 2 * i},
            "indices": 2 * i + 1, "mode": 4}]}),
        );
        nodes.push(json!({"mesh": i, "translation": [t.x, t.y, t.z]}));
        children.push(i + 1); // node 0 is the root
    }
    let root =
        json!({"name": "root", "matrix": root_matrix().to_cols_array(), "children": children});
    nodes.insert(0, root);
    let json = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": nodes,
        "meshes": meshes,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    (obj, json, bin)
}

fn render(scene: &Scene) -> Vec<f32> {
    let d = scene.defaults;
    let settings = Settings {
        radius: d.radius,
        voxels_per_radius: 4.0,
        width: 64,
        height: 64,
    };
    validated(|ctx| {
        let mut r = SlicemapAo::new(ctx, scene, settings).unwrap();
        r.render(&d.camera()).unwrap().0
    })
}

fn load(path: &Path) -> Scene {
    Scene::from_arg(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn the_same_scene_as_obj_glb_and_gltf_gives_the_same_image() {
    let (obj, json, bin) = write_files(&source_objects());
    let obj_path = tmp("scene.obj");
    std::fs::write(&obj_path, obj).unwrap();
    let glb_path = tmp("scene.glb");
    std::fs::write(&glb_path, glb(&json, &bin)).unwrap();
    // The same document with its buffer in a file beside it, the URI percent-encoded.
    let mut external = json.clone();
    external["buffers"][0]["uri"] = json!("scene%20data.bin");
    std::fs::write(tmp("scene data.bin"), &bin).unwrap();
    let gltf_path = tmp("scene.GLTF");
    std::fs::write(&gltf_path, serde_json::to_vec(&external).unwrap()).unwrap();

    let from_obj = load(&obj_path);
    let reference = render(&from_obj);
    assert!(reference.iter().any(|a| *a < 0.8));
    for path in [&glb_path, &gltf_path] {
        let s = load(path);
        assert_eq!(s.objects.len(), from_obj.objects.len());
        for (a, b) in s.objects.iter().zip(&from_obj.objects) {
            // The OBJ loader renumbers vertices as faces use them: compare corners.
            let corners = |o: &Object| {
                (0..o.triangles.len())
                    .map(|t| o.triangle(t))
                    .collect::<Vec<_>>()
            };
            assert_eq!(corners(a), corners(b), "{}", a.name);
            assert_eq!(a.is_closed(), b.is_closed(), "{}", a.name);
        }
        assert!(!s.objects.last().unwrap().is_closed(), "the awning is open");
        assert_eq!(s.defaults.radius, from_obj.defaults.radius);
        let ao = render(&s);
        let max = ao
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        eprintln!("{}: max |AO - OBJ's AO| {max}", path.display());
        assert_eq!(ao, reference, "{}", path.display());
    }
}

#[test]
fn normals_follow_the_inverse_transpose_and_strips_and_fans_are_triangles() {
    // Two triangles in the tilted plane x = -z, with the plane's normal at every vertex; the
    // node scales non-uniformly and turns about x, so that normals transformed like positions
    // would leave the surface.
    let positions: [[f32; 3]; 4] = [[0., 0., 0.], [1., 0., -1.], [0., 1., 0.], [1., 1., -1.]];
    let n = std::f32::consts::FRAC_1_SQRT_2;
    let mut bin = Vec::new();
    for v in positions.iter().chain(&[[n, 0., n]; 4]) {
        v.iter()
            .for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
    }
    std::fs::write(tmp("tilted.bin"), &bin).unwrap();
    let (s, c) = (0.5f64.sqrt(), 0.5f64.sqrt());
    let accessor = |view: usize, min: [f32; 3], max: [f32; 3]| {
        json!({"bufferView": view, "componentType": 5126, "count": 4, "type": "VEC3",
            "min": min, "max": max})
    };
    let primitive = |mode: u32| json!({"attributes": {"POSITION": 0, "NORMAL": 1}, "mode": mode});
    let doc = json!({
        "asset": {"version": "2.0"},
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "scale": [2.0, 1.0, 0.5], "rotation": [s, 0.0, 0.0, c]}],
        "meshes": [{"primitives": [primitive(5), primitive(6)]}],
        "accessors": [accessor(0, [0., 0., -1.], [1., 1., 0.]), accessor(1, [n, 0., n], [n, 0., n])],
        "bufferViews": [{"buffer": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 48}],
        "buffers": [{"byteLength": 96, "uri": "tilted.bin"}],
    });
    let path = tmp("tilted.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load(&path);
    // One object per primitive: the strip (4 indices: 2 triangles) and the fan (2 triangles).
    assert_eq!(scene.objects.len(), 2);
    for o in &scene.objects {
        assert_eq!(o.triangles.len(), 2, "{}", o.name);
        let normals = o.normals.as_ref().expect("the file has normals");
        for t in 0..o.triangles.len() {
            let [a, b, d] = o.triangle(t);
            let face = (b - a).cross(d - a).normalize();
            for &k in &o.triangles[t] {
                let n = normals[k as usize];
                assert!(
                    (n.length() - 1.0).abs() < 1e-6,
                    "{}: |n| = {}",
                    o.name,
                    n.length()
                );
                assert!(
                    n.cross(face).length() < 1e-6,
                    "{}: normal {n} off the face's {face}",
                    o.name
                );
            }
        }
    }
    // The node's first vertex sits at the origin; (0, 1, 0) is scaled by 1 and turned a quarter
    // about x onto (0, 0, 1).
    let p = scene.objects[0].positions[2];
    assert!((p - DVec3::new(0.0, 0.0, 1.0)).length() < 1e-6, "{p}");
}
