//! Loader fuzzing: OBJ, glTF (JSON + .bin) and GLB files mutated from valid ones (truncation,
//! byte flips, huge counts and indices, NaN and infinite numbers, node cycles, missing or
//! short buffers, bad accessors) load as a valid scene or fail with a one-line error, never a
//! panic, each within a second, through the CPU work `render` does before the GPU (bounds,
//! closedness, thin-solid thickness, the grid). Files that once failed are kept under
//! tests/data/fuzz and replayed.

mod common;

use common::{glb, glb_container};
use serde_json::{json, Value};
use slicemap_ao::tooling::scene::Scene;
use slicemap_ao::SliceGrid;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// xorshift64*: a fixed seed gives the same cases on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// A box, an open plane and a thin plate, with normals and a quad face, negative indices and
/// texture coordinates: most of what the OBJ reader handles.
const OBJ: &str = "o box
v -1 0 -1
v 1 0 -1
v 1 1 -1
v -1 1 -1
v -1 0 1
v 1 0 1
v 1 1 1
v -1 1 1
vn 0 0 -1
vt 0 0
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
o plane
v -3 0 -3
v 3 0 -3
v 3 0 3
v -3 0 3
f -4/1/1 -3/1/1 -2/1/1 -1/1/1
o plate
v 2 0 0
v 2.01 0 0
v 2.01 1 0
v 2 1 0
v 2 0 1
v 2.01 0 1
v 2.01 1 1
v 2 1 1
f -8 -6 -7
f -8 -5 -6
f -4 -3 -2
f -4 -2 -1
f -8 -7 -3
f -8 -3 -4
f -7 -6 -2
f -7 -2 -3
f -6 -5 -1
f -6 -1 -2
f -5 -8 -4
f -5 -4 -1
";

/// Numbers a mutation puts in place of a number.
const HOSTILE_NUMBERS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e39",
    "-1e39",
    "3.5e38",
    "1e-320",
    "0",
    "-0",
    "-1",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "99999999999999999999",
    "-2147483649",
];

/// Lines a mutation inserts into an OBJ.
const HOSTILE_LINES: &[&str] = &[
    "f",
    "f 1",
    "f 1 2",
    "f 1 2 99999999",
    "f -99999999 1 2",
    "f 0 1 2",
    "f 1/2/3 4//5 6",
    "f 1 1 1",
    "v",
    "v 1 2",
    "v nan 0 0",
    "v 1e300 0 0",
    "vn nan nan nan",
    "o",
    "g",
    "usemtl missing",
    "mtllib missing.mtl",
    "l 1 2",
    "p 1",
    "\u{0}\u{1}\u{2}",
];

fn mutate_text(rng: &mut Rng, text: &str) -> Vec<u8> {
    let mut bytes = text.as_bytes().to_vec();
    match rng.below(6) {
        0 => bytes.truncate(rng.below(bytes.len())),
        1 => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(bytes.len());
                bytes[at] = rng.next() as u8;
            }
        }
        2 | 3 => {
            // A number replaced by a hostile one.
            let tokens: Vec<&str> = text.split(' ').collect();
            let mut out = Vec::new();
            let target = rng.below(tokens.len());
            for (i, t) in tokens.iter().enumerate() {
                if i == target || rng.below(40) == 0 {
                    out.push(rng.pick(HOSTILE_NUMBERS).to_string());
                } else {
                    out.push(t.to_string());
                }
            }
            bytes = out.join(" ").into_bytes();
        }
        4 => {
            let lines: Vec<&str> = text.lines().collect();
            let at = rng.below(lines.len() + 1);
            let mut out: Vec<&str> = lines[..at].to_vec();
            for _ in 0..1 + rng.below(3) {
                out.push(*rng.pick(HOSTILE_LINES));
            }
            out.extend(&lines[at..]);
            bytes = out.join("\n").into_bytes();
        }
        _ => {
            // A line repeated many times: counts the reader must not trust.
            let lines: Vec<&str> = text.lines().collect();
            let line = rng.pick(&lines).to_string();
            let mut out = text.to_string();
            for _ in 0..2000 {
                out.push('\n');
                out.push_str(&line);
            }
            bytes = out.into_bytes();
        }
    }
    bytes
}

/// A valid glTF document: a two-object scene (a box and a plane) under a root node with a
/// matrix, positions (f32) and indices (u16 for one, u32 for the other) in one buffer.
fn gltf_document() -> (Value, Vec<u8>) {
    let boxes: [[f32; 3]; 8] = [
        [-1.0, 0.0, -1.0],
        [1.0, 0.0, -1.0],
        [1.0, 1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [-1.0, 1.0, 1.0],
    ];
    let box_indices: [u16; 36] = [
        0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6,
        3, 0, 4, 3, 4, 7,
    ];
    let plane: [[f32; 3]; 4] = [
        [-3.0, 0.0, -3.0],
        [3.0, 0.0, -3.0],
        [3.0, 0.0, 3.0],
        [-3.0, 0.0, 3.0],
    ];
    let plane_indices: [u32; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin = Vec::new();
    let mut push = |bytes: &[u8]| {
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        (offset, bytes.len())
    };
    let views: Vec<(usize, usize)> = vec![
        push(bytemuck::cast_slice(&boxes)),
        push(bytemuck::cast_slice(&box_indices)),
        push(bytemuck::cast_slice(&plane)),
        push(bytemuck::cast_slice(&plane_indices)),
    ];
    let json = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "root", "matrix": [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.5, 0.0, 0.0, 1.0], "children": [1, 2]},
            {"mesh": 0, "translation": [0.0, 0.0, 0.0]},
            {"mesh": 1, "scale": [1.0, 1.0, 1.0]}
        ],
        "meshes": [
            {"name": "box", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]},
            {"name": "plane", "primitives": [{"attributes": {"POSITION": 2}, "indices": 3}]}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-1.0, 0.0, -1.0], "max": [1.0, 1.0, 1.0]},
            {"bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-3.0, 0.0, -3.0], "max": [3.0, 0.0, 3.0]},
            {"bufferView": 3, "componentType": 5125, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": views.iter().map(|(o, l)| json!({"buffer": 0, "byteOffset": o, "byteLength": l})).collect::<Vec<_>>(),
        "buffers": [{"byteLength": bin.len()}],
    });
    (json, bin)
}

/// Every number and index of `v`, as JSON pointers.
fn number_paths(v: &Value, path: String, out: &mut Vec<String>) {
    match v {
        Value::Number(_) => out.push(path),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                number_paths(x, format!("{path}/{i}"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                number_paths(x, format!("{path}/{k}"), out);
            }
        }
        _ => {}
    }
}

/// Every key of `v`, as (object pointer, key).
fn key_paths(v: &Value, path: String, out: &mut Vec<(String, String)>) {
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                key_paths(x, format!("{path}/{i}"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                out.push((path.clone(), k.clone()));
                key_paths(x, format!("{path}/{k}"), out);
            }
        }
        _ => {}
    }
}

/// A mutated glTF document and buffer; the JSON may come back as text that is not JSON.
fn mutate_gltf(rng: &mut Rng, json: &Value, bin: &[u8]) -> (Vec<u8>, Vec<u8>) {
    let mut json = json.clone();
    let mut bin = bin.to_vec();
    let mut text = None;
    match rng.below(9) {
        0 | 1 => {
            let mut paths = Vec::new();
            number_paths(&json, String::new(), &mut paths);
            let path = rng.pick(&paths).clone();
            let hostile = *rng.pick(HOSTILE_NUMBERS);
            match serde_json::from_str::<Value>(hostile) {
                Ok(n) => *json.pointer_mut(&path).unwrap() = n,
                Err(_) => {
                    // nan, inf: not JSON; written as the bare word, as a broken exporter would.
                    *json.pointer_mut(&path).unwrap() = json!("@@HOSTILE@@");
                    text = Some(
                        serde_json::to_string(&json)
                            .unwrap()
                            .replace("\"@@HOSTILE@@\"", hostile),
                    );
                }
            }
        }
        2 => {
            let mut keys = Vec::new();
            key_paths(&json, String::new(), &mut keys);
            let (object, key) = rng.pick(&keys).clone();
            if let Some(Value::Object(o)) = json.pointer_mut(&object) {
                o.remove(&key);
            }
        }
        3 => {
            // A cycle: a child node lists the root (or itself) as its child.
            let child = 1 + rng.below(2);
            let back = rng.below(3);
            json["nodes"][child]["children"] = json!([back]);
        }
        4 => {
            // Huge counts and offsets on an accessor or a view.
            let a = rng.below(4);
            let huge = *rng.pick(&[u32::MAX as u64, 1 << 31, 1 << 40, 1000, 37]);
            match rng.below(3) {
                0 => json["accessors"][a]["count"] = json!(huge),
                1 => json["accessors"][a]["byteOffset"] = json!(huge),
                _ => json["bufferViews"][a]["byteOffset"] = json!(huge),
            }
        }
        5 => {
            // A bad accessor: another component type, type or view.
            let a = rng.below(4);
            match rng.below(3) {
                0 => {
                    json["accessors"][a]["componentType"] =
                        json!(*rng.pick(&[5120, 5121, 5122, 5123, 5125, 5126, 0, 9999]))
                }
                1 => {
                    json["accessors"][a]["type"] =
                        json!(*rng.pick(&["SCALAR", "VEC2", "VEC4", "MAT4", "BOGUS"]))
                }
                _ => json["accessors"][a]["bufferView"] = json!(rng.below(8)),
            }
        }
        6 => {
            // A short or missing buffer.
            if rng.below(2) == 0 {
                bin.truncate(rng.below(bin.len()));
            } else {
                json["buffers"][0]["byteLength"] = json!(bin.len() * (2 + rng.below(5)));
            }
        }
        7 => {
            // Indices out of range.
            let at = rng.below(bin.len() / 4) * 4;
            bin[at..at + 4].copy_from_slice(&(rng.next() as u32).to_le_bytes());
        }
        _ => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(bin.len());
                bin[at] = rng.next() as u8;
            }
        }
    }
    let text = text.unwrap_or_else(|| serde_json::to_string(&json).unwrap());
    (text.into_bytes(), bin)
}

/// What `render` does with a scene on the CPU before the GPU: its box, each object's
/// closedness and thickness, the grid.
fn prepare(scene: &Scene) -> Result<(), String> {
    let bounds = scene.bounds();
    for o in &scene.objects {
        let _ = o.is_closed();
        let t = o.signed_thickness();
        if !t.is_finite() {
            return Err(format!("object '{}': thickness {t}", o.name));
        }
    }
    let _ = SliceGrid::lattice(&bounds, scene.defaults.radius, 4.0);
    Ok(())
}

/// Loads `path` as `render --scene` does and prepares it: a one-line error or a scene, no
/// panic, under a second.
fn check_file(path: &Path, case: &str) {
    let start = Instant::now();
    let outcome = std::panic::catch_unwind(|| match Scene::from_arg(path.to_str().unwrap()) {
        Ok(scene) => prepare(&scene),
        Err(e) => {
            let message = e.to_string();
            assert!(
                !message.trim().is_empty() && !message.trim().contains('\n'),
                "{case}: not a one-line error: {message:?}"
            );
            Ok(())
        }
    });
    let elapsed = start.elapsed();
    match outcome {
        Ok(Ok(())) => {}
        Ok(Err(e)) => panic!("{case}: loaded into a scene that is not valid: {e}"),
        Err(_) => {
            let kept = std::env::temp_dir().join(format!("slicemap-ao-fuzz-failure-{case}"));
            let _ = std::fs::copy(path, &kept);
            panic!(
                "{case}: the loader panicked (file kept at {})",
                kept.display()
            );
        }
    }
    assert!(elapsed < Duration::from_secs(1), "{case}: took {elapsed:?}");
}

fn work_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slicemap-ao-fuzz-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `cases` mutated files of each of the three kinds, from `seed`.
fn fuzz(cases: usize, seed: u64) {
    let dir = work_dir(&format!("{seed}"));
    let mut rng = Rng(seed);
    let (json, bin) = gltf_document();
    // The unmutated files are valid scenes.
    for (name, bytes) in [
        ("valid.obj", OBJ.as_bytes().to_vec()),
        ("valid.glb", glb(&json, &bin)),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        Scene::from_arg(path.to_str().unwrap()).expect(name);
    }
    for case in 0..cases {
        let obj = dir.join("case.obj");
        std::fs::write(&obj, mutate_text(&mut rng, OBJ)).unwrap();
        check_file(&obj, &format!("{seed}-{case}.obj"));

        let (text, data) = mutate_gltf(&mut rng, &json, &bin);
        let glb_path = dir.join("case.glb");
        let mut glb_bytes = glb_container(&text, &data);
        if rng.below(4) == 0 {
            // The container itself damaged.
            match rng.below(2) {
                0 => glb_bytes.truncate(rng.below(glb_bytes.len())),
                _ => {
                    let at = rng.below(24);
                    glb_bytes[at] = rng.next() as u8;
                }
            }
        }
        std::fs::write(&glb_path, glb_bytes).unwrap();
        check_file(&glb_path, &format!("{seed}-{case}.glb"));

        // The same document as .gltf with an external buffer (sometimes missing).
        let gltf_path = dir.join("case.gltf");
        let text = String::from_utf8_lossy(&text).replacen(
            "\"buffers\":[{",
            "\"buffers\":[{\"uri\":\"case.bin\",",
            1,
        );
        std::fs::write(&gltf_path, text).unwrap();
        let bin_path = dir.join("case.bin");
        if rng.below(10) == 0 {
            let _ = std::fs::remove_file(&bin_path);
        } else {
            std::fs::write(&bin_path, &data).unwrap();
        }
        check_file(&gltf_path, &format!("{seed}-{case}.gltf"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// 700 cases of each kind: 2,100 files.
#[test]
fn mutated_obj_gltf_and_glb_files_load_or_fail_in_one_line() {
    fuzz(700, 0x5eed_0b1e);
}

/// 100,002 files (`cargo test --release --test loader_fuzz -- --ignored`).
#[test]
#[ignore]
fn a_hundred_thousand_mutated_files() {
    fuzz(33_334, 0xf00d_cafe);
}

/// Every file that ever failed, kept as it was.
#[test]
fn files_that_once_failed_still_load_or_fail_in_one_line() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for f in &files {
        check_file(f, &f.file_name().unwrap().to_string_lossy());
    }
}
