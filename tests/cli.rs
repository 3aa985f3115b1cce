//! The command-line contract: output, JSON shape, and bad input.

use slicemap_ao::SlicemapLayout;
use std::path::PathBuf;
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("slicemap-ao-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slicemap-ao"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn json_has_the_documented_shape_and_a_16_bit_png_is_written() {
    let out = tmp("json.png");
    let o = run(&[
        "render",
        "--size",
        "48x32",
        "--frames",
        "1",
        "--validate",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    for pass in ["voxelize", "repack", "gbuffer", "ao"] {
        assert!(v["passes"][pass].as_f64().unwrap() > 0.0, "pass {pass}");
    }
    assert_eq!(
        v["passes"]["denoise"], 0.0,
        "the volumetric method runs no denoiser"
    );
    let dims: Vec<u64> = v["grid"]["dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_u64().unwrap())
        .collect();
    assert_eq!(dims.len(), 3);
    assert_eq!(v["grid"]["depth_axis"], "y");
    assert_eq!(v["grid"]["attachments"], 1);
    assert!(v["grid"]["voxel"].as_f64().unwrap() > 0.0);
    assert_eq!(v["validation"]["errors"], 0);
    assert_eq!(v["validation"]["warnings"], 0);
    let img = image::open(&out).unwrap();
    assert_eq!(img.color(), image::ColorType::L16);
    assert_eq!((img.width(), img.height()), (48, 32));
    let px = img.to_luma16();
    assert_eq!(
        px.get_pixel(0, 0)[0],
        65535,
        "the top-left corner sees no geometry"
    );
    assert!(
        px.pixels().any(|p| p[0] < 60000),
        "some occlusion somewhere"
    );
}

/// `--count-loads` adds the mean loads per shaded pixel; `--ao-scale 0.5` (and the cosine
/// estimator at any scale) times the upsample; the grid names its layout and the slicemap's
/// memory.
#[test]
fn json_reports_loads_the_upsample_and_the_slicemap_memory() {
    let out = tmp("loads.png");
    let json_with = |estimator: &str, extra: &[&str]| -> serde_json::Value {
        let mut args = vec![
            "render",
            "--size",
            "48x32",
            "--frames",
            "1",
            "--json",
            "--out",
            out.to_str().unwrap(),
            "--estimator",
            estimator,
        ];
        args.extend(extra);
        let o = run(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
    };
    let json = |extra: &[&str]| json_with("sphere", extra);
    let full = json(&["--count-loads"]);
    let loads = full["ao_loads_per_pixel"].as_f64().unwrap();
    assert!(
        loads > 1.0 && loads <= 24.0,
        "{loads} loads per pixel at K = 4"
    );
    assert_eq!(
        full["passes"]["upsample"], 0.0,
        "no upsample at full resolution"
    );
    assert_eq!(full["grid"]["layout"], "bricks4x2");
    assert!(full["grid"]["memory_bytes"].as_u64().unwrap() > 0);
    let half = json(&["--ao-scale", "0.5"]);
    assert!(half["passes"]["upsample"].as_f64().unwrap() > 0.0);
    assert!(
        half.get("ao_loads_per_pixel").is_none(),
        "counted only when asked"
    );
    let bytes = json(&["--layout", "bytes", "--count-loads"]);
    assert!(bytes["ao_loads_per_pixel"].as_f64().unwrap() > 3.0 * loads);
    // The cosine estimator: its samples are resolved by the upsample pass at full resolution
    // too.
    let cosine = json_with("cosine", &["--count-loads"]);
    assert!(cosine["passes"]["upsample"].as_f64().unwrap() > 0.0);
    assert!(cosine["ao_loads_per_pixel"].as_f64().unwrap() > loads);
}

#[test]
fn bad_input_fails_with_one_line_and_writes_nothing() {
    let obj_nan = tmp("nan.obj");
    std::fs::write(&obj_nan, "o a\nv 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n").unwrap();
    let obj_range = tmp("range.obj");
    std::fs::write(&obj_range, "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
    let not_obj = tmp("garbage.obj");
    std::fs::write(&not_obj, [0u8, 159, 146, 150, 1, 2, 3]).unwrap();
    let obj_inf = tmp("inf.obj");
    std::fs::write(&obj_inf, "o a\nv 0 0 0\nv 1 0 0\nv 0 -inf 0\nf 1 2 3\n").unwrap();
    let text = tmp("text.obj");
    std::fs::write(&text, "This is a note, not a mesh.\nIt has two lines.\n").unwrap();
    let empty = tmp("empty.obj");
    std::fs::write(&empty, "").unwrap();
    let directory = tmp("a-directory.obj");
    std::fs::create_dir_all(&directory).unwrap();
    let points_only = tmp("points.obj");
    std::fs::write(&points_only, "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["--scene", "/nonexistent/scene.obj"],
        vec!["--scene", obj_nan.to_str().unwrap()],
        vec!["--scene", obj_range.to_str().unwrap()],
        vec!["--scene", not_obj.to_str().unwrap()],
        vec!["--scene", obj_inf.to_str().unwrap()],
        vec!["--scene", text.to_str().unwrap()],
        vec!["--scene", empty.to_str().unwrap()],
        vec!["--scene", points_only.to_str().unwrap()],
        vec!["--scene", directory.to_str().unwrap()],
        vec!["--scene", "builtin:nope"],
        vec!["--size", "0x10"],
        vec!["--size", "100000x100000"],
        vec!["--size", "banana"],
        vec!["--size", "16384x16384"], // within the device's limits, over its memory
        vec!["--radius", "0"],
        vec!["--radius", "-1"],
        vec!["--radius", "nan"],
        vec!["--radius", "inf"],
        // No single grid, and not even one cascade level within the budget.
        vec!["--grid-budget-mib", "1", "--voxels-per-radius", "64"],
        vec!["--grid-budget-mib", "0"],
        vec!["--levels", "7"],
        vec!["--levels", "0"],
        vec!["--eye", "1,nan,2"],
        vec!["--eye", "1,2"],
        vec!["--fovy", "180"],
        vec!["--fovy", "0"],
        vec!["--fovy", "-3"],
        vec!["--fovy", "nan"],
        vec!["--ortho", "0"],
        vec!["--ortho", "-2"],
        vec!["--ortho", "nan"],
        vec!["--ortho", "inf"],
        vec!["--voxels-per-radius", "0"],
        vec!["--voxels-per-radius", "nan"],
        vec!["--eye", "0.3,0.4,0.2"], // eye on the target
        vec!["--out", "/nonexistent-dir/ao.png"],
        vec!["--method", "hbao"],
        vec!["--method", "ssao", "--ssao-samples", "0"],
        vec!["--method", "gtao", "--gtao-slices", "1000"],
        vec!["--method", "gtao", "--gtao-denoise", "2"],
        vec!["--ao-scale", "0.3"],
        vec!["--ao-scale", "nan"],
        vec!["--layout", "bricks9x9"],
        vec!["--layout", "bytes", "--ao-scale", "0.5"],
        vec!["--thin-rule", "parity"],
        // Too large for the exact reference: refused before rendering.
        vec!["--scene", "builtin:city2km", "--score"],
    ];
    for case in cases {
        let out = tmp("bad.png");
        let _ = std::fs::remove_file(&out);
        let mut args = vec!["render", "--frames", "1"];
        // Each option once: a repeated --size would fail in clap, for the wrong reason.
        if !case.contains(&"--size") {
            args.extend(["--size", "16x16"]);
        }
        args.extend(&case);
        if !case.contains(&"--out") {
            args.extend(["--out", out.to_str().unwrap()]);
        }
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{case:?} succeeded");
        assert!(o.status.code().is_some(), "{case:?} died of a signal");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{case:?}: not one line:\n{err}"
        );
        assert!(!err.contains("panicked"), "{case:?} panicked: {err}");
        assert!(!out.exists(), "{case:?} wrote an output file");
    }
}

/// What one grid cannot hold (over 1024 slices, over memory, over the device's raster) renders
/// with camera-centred cascade levels within the default 64 MiB budget.
#[test]
fn render_accepts_a_scene_of_any_size() {
    let wide = tmp("wide.obj");
    std::fs::write(
        &wide,
        "o plane\nv -50 0 -50\nv 50 0 -50\nv 50 0 50\nv -50 0 50\nf 1 2 3 4\n",
    )
    .unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["--radius", "0.0001"],                            // over 1024 slices
        vec!["--scene", "builtin:plane", "--radius", "0.004"], // over memory: 8008x508x8008
        // 8 slices, but a 40008 x 40008 raster: over the device's image limit.
        vec!["--scene", wide.to_str().unwrap(), "--radius", "0.01"],
    ];
    for case in cases {
        let out = tmp("any-size.png");
        let mut args = vec!["render", "--frames", "1", "--size", "16x16", "--json"];
        args.extend(&case);
        args.extend(["--out", out.to_str().unwrap()]);
        let o = run(&args);
        assert!(
            o.status.success(),
            "{case:?} failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let grid = &json["grid"];
        let levels = grid["levels"].as_array().unwrap();
        assert!(levels.len() > 1, "{case:?}: {grid}");
        for l in levels {
            assert_eq!(l["dims"], levels[0]["dims"], "{case:?}: levels of one size");
            assert_eq!(l["origin"].as_array().unwrap().len(), 3);
            assert!(["x", "y", "z"].contains(&l["depth_axis"].as_str().unwrap()));
        }
        let voxels: Vec<f64> = levels
            .iter()
            .map(|l| l["voxel"].as_f64().unwrap())
            .collect();
        assert!(voxels.windows(2).all(|v| v[1] == 2.0 * v[0]), "{voxels:?}");
        assert!(grid["memory_bytes"].as_u64().unwrap() <= 64 << 20);
        assert!(out.exists());
    }
}

/// A one-triangle glTF document: positions in buffer 0 (36 bytes), with `edit` applied.
fn triangle_gltf(name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut doc = serde_json::json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 4}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
            "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0]}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "buffers": [{"byteLength": 36, "uri": "triangle.bin"}],
    });
    edit(&mut doc);
    let path = tmp(name);
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    path
}

#[test]
fn bad_gltf_fails_with_one_line_naming_the_problem() {
    let positions: Vec<u8> = [0f32, 0., 0., 1., 0., 0., 0., 1., 0.]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(tmp("triangle.bin"), &positions).unwrap();
    let garbage = tmp("garbage.glb");
    std::fs::write(&garbage, [0u8, 159, 146, 150, 1, 2, 3]).unwrap();
    let text = tmp("text.gltf");
    std::fs::write(&text, "This is a note, not a scene.\n").unwrap();
    let cases: Vec<(PathBuf, &str)> = vec![
        (tmp("nonexistent.gltf"), "no such file"),
        (garbage, "not a readable glTF file"),
        (text, "not a readable glTF file"),
        (
            triangle_gltf("no-buffer.gltf", |d| {
                d["buffers"][0]["uri"] = "missing.bin".into()
            }),
            "external buffer",
        ),
        (
            triangle_gltf("short.gltf", |d| d["buffers"][0]["byteLength"] = 48.into()),
            "36 bytes, 48 declared",
        ),
        (
            triangle_gltf("points.gltf", |d| {
                d["meshes"][0]["primitives"][0]["mode"] = 0.into()
            }),
            "only triangle primitives",
        ),
        (
            triangle_gltf("no-positions.gltf", |d| {
                d["meshes"][0]["primitives"][0]["attributes"] = serde_json::json!({"NORMAL": 0})
            }),
            "POSITION",
        ),
        (
            triangle_gltf("cycle.gltf", |d| {
                d["nodes"] = serde_json::json!([{"mesh": 0, "children": [1]}, {"children": [0]}])
            }),
            "its own ancestor",
        ),
        (
            triangle_gltf("no-mesh.gltf", |d| d["nodes"][0] = serde_json::json!({})),
            "no triangle primitives",
        ),
    ];
    for (scene, expected) in cases {
        let out = tmp("bad-gltf.png");
        let _ = std::fs::remove_file(&out);
        let o = run(&[
            "render",
            "--frames",
            "1",
            "--size",
            "16x16",
            "--scene",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        let name = scene.file_name().unwrap().to_string_lossy();
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{name}: not one line:\n{err}"
        );
        assert!(err.contains(expected), "{name}: '{expected}' not in: {err}");
        assert!(!out.exists(), "{name} wrote an output file");
    }
    // The valid triangle renders.
    let good = triangle_gltf("good.gltf", |_| {});
    let out = tmp("good-gltf.png");
    let o = run(&["render", "--frames", "1", "--size", "16x16", "--scene"]
        .into_iter()
        .chain([good.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .collect::<Vec<_>>());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
}

#[test]
fn animate_reports_frames_flicker_and_the_static_cache_saving() {
    let o = run(&[
        "animate",
        "--scene",
        "builtin:many",
        "--size",
        "32x32",
        "--frames",
        "4",
        "--uncached-frames",
        "2",
        "--validate",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON object on stdout");
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 4);
    for f in frames {
        for pass in ["voxelize", "repack", "gbuffer", "ao"] {
            assert!(f[pass].as_f64().unwrap() > 0.0);
        }
    }
    let flicker = v["flicker"]["mean"].as_f64().unwrap();
    assert!(flicker.is_finite() && (0.0..=1.0).contains(&flicker));
    let cached = v["static_cache"]["voxelize_ms"].as_f64().unwrap();
    let uncached = v["static_cache"]["voxelize_ms_all_dynamic"]
        .as_f64()
        .unwrap();
    assert!(cached > 0.0 && uncached > 0.0);
    assert!(v["memory"]["rss_end_kib"].as_u64().unwrap() > 0);
    assert_eq!(v["validation"]["errors"], 0);
    assert_eq!(v["validation"]["warnings"], 0);
}

#[test]
fn render_methods_report_their_name_and_time_only_their_passes() {
    // (method, extra arguments, whether a denoise pass runs): GTAO's denoiser is on by default.
    let cases: [(&str, &[&str], bool); 3] = [
        ("ssao", &[], false),
        ("gtao", &[], true),
        ("gtao", &["--gtao-denoise", "0"], false),
    ];
    for (method, extra, denoised) in cases {
        let out = tmp(&format!("{method}-{denoised}.png"));
        let mut args = vec![
            "render", "--method", method, "--size", "32x32", "--frames", "1",
        ];
        args.extend(extra);
        args.extend(["--validate", "--json", "--out", out.to_str().unwrap()]);
        let o = run(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["method"], method);
        assert!(v["passes"]["ao"].as_f64().unwrap() > 0.0);
        let denoise = v["passes"]["denoise"].as_f64().unwrap();
        assert_eq!(
            denoise > 0.0,
            denoised,
            "{method} {extra:?}: denoise {denoise} ms"
        );
        for pass in ["voxelize", "repack"] {
            assert_eq!(v["passes"][pass], 0.0, "{method} {extra:?}: {pass}");
        }
        assert_eq!(v["validation"]["errors"], 0);
        assert_eq!(v["validation"]["warnings"], 0);
        assert!(image::open(&out).is_ok());
    }
}

#[test]
fn ortho_renders_every_method_and_ignores_fovy() {
    for method in ["volumetric", "ssao", "gtao"] {
        let out = tmp(&format!("ortho-{method}.png"));
        let mut args = vec![
            "render", "--method", method, "--ortho", "6", "--fovy", "500",
        ];
        args.extend(["--size", "32x32", "--frames", "1", "--validate", "--json"]);
        args.extend(["--out", out.to_str().unwrap()]);
        let o = run(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["method"], method);
        assert_eq!(v["validation"]["errors"], 0);
        assert_eq!(v["validation"]["warnings"], 0);
        let px = image::open(&out).unwrap().to_luma16();
        assert!(px.pixels().any(|p| p[0] < 60000), "{method}: no occlusion");
    }
}

/// `report --quick` under validation: every file is written, every number is finite, and the
/// CSV has one row per configuration and scene.
#[test]
fn quick_report_writes_every_file_with_finite_numbers() {
    let dir = tmp("report");
    let _ = std::fs::remove_dir_all(&dir);
    let o = run(&[
        "report",
        "--quick",
        "--validate",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("Pareto front"), "{stdout}");
    let scenes = slicemap_ao::tooling::report::REPORT_SCENE_NAMES;
    let mut pngs = vec!["error_vs_time".to_string()];
    pngs.extend(scenes.iter().map(|s| s.to_string()));
    for name in &pngs {
        let img = image::open(dir.join(format!("{name}.png"))).expect(name);
        assert!(img.width() > 32 && img.height() > 32, "{name}");
    }
    let csv = std::fs::read_to_string(dir.join("report.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.join(","), slicemap_ao::tooling::report::CSV_HEADER);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let plan = slicemap_ao::tooling::report::ReportPlan::quick();
    let per_scene = plan.sizes.len() * plan.voxels_per_radius.len()
        + plan.half_resolution.len()
        + plan.layouts.len()
        // The cosine estimator: at every K, at other direction counts, at half resolution.
        + plan.voxels_per_radius.len()
        + plan.cosine_directions.len()
        + 1
        + plan.ssao_samples.len()
        + plan.gtao.len() * plan.gtao_denoise_passes.len();
    assert_eq!(rows.len(), per_scene * scenes.len());
    for row in &rows {
        assert_eq!(row.len(), header.len(), "{row:?}");
        assert!(scenes.contains(&row[0]), "{row:?}");
        assert!(["volumetric", "ssao", "gtao"].contains(&row[1]), "{row:?}");
        for (name, value) in header.iter().zip(row).skip(3) {
            if *name == "layout" {
                assert!(
                    SlicemapLayout::from_name(value).is_ok(),
                    "{value} in {row:?}"
                );
                continue;
            }
            let x: f64 = value.parse().unwrap_or_else(|_| panic!("{name} = {value}"));
            assert!(x.is_finite(), "{name} = {value} in {row:?}");
        }
        let field = |name: &str| -> f64 {
            row[header.iter().position(|h| *h == name).unwrap()]
                .parse()
                .unwrap()
        };
        assert!(field("pixels") > 0.0 && field("method_ms") > 0.0 && field("ao_ms") > 0.0);
        for e in ["exact_mae", "rt_mae", "exact_p99", "rt_rmse"] {
            assert!((0.0..=1.0).contains(&field(e)), "{e} in {row:?}");
        }
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for scene in scenes {
        assert!(
            md.contains(&format!("## {scene}")),
            "report.md lacks {scene}"
        );
    }
    assert!(md.contains("Pareto front") && !md.contains("NaN") && !md.contains(" inf"));
    // Bad output directory: one line, exit 1, nothing written.
    let file = dir.join("report.csv");
    let o = run(&[
        "report",
        "--quick",
        "--out",
        file.join("sub").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr)
            .trim_end()
            .lines()
            .count(),
        1
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn bent_normals_are_a_16_bit_rgb_png_and_bad_options_are_refused() {
    let (out, bent) = (tmp("bent-ao.png"), tmp("bent.png"));
    let plain = tmp("plain-ao.png");
    let common = ["render", "--size", "48x32", "--frames", "1", "--validate"];
    let o = run(&[
        &common[..],
        &[
            "--out",
            out.to_str().unwrap(),
            "--bent-normals",
            bent.to_str().unwrap(),
        ],
    ]
    .concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&[&common[..], &["--out", plain.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The AO file is the same with and without bent normals.
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&plain).unwrap());
    let img = image::open(&bent).unwrap();
    assert_eq!(img.color(), image::ColorType::Rgb16);
    let ao = image::open(&out).unwrap().to_luma16();
    let rgb = img.to_rgb16();
    let (mut background, mut unit) = (0, 0);
    for (a, p) in ao.pixels().zip(rgb.pixels()) {
        if p.0 == [0, 0, 0] {
            background += 1;
            // Background pixels see no geometry: AO 1.
            assert_eq!(a.0[0], 65535);
            continue;
        }
        let b = p.0.map(|c| c as f64 / 65535.0 * 2.0 - 1.0);
        let length = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        assert!((length - 1.0).abs() < 1e-3, "{:?}: length {length}", p.0);
        unit += 1;
    }
    assert!(background > 0 && unit > 0, "{background} {unit}");
    assert!(
        !std::fs::read_dir(bent.parent().unwrap()).unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains(".tmp"))
    );

    for (args, expected) in [
        (&["--albedo", "1.5"][..], "--albedo must be in [0, 1]"),
        (&["--albedo", "-0.1"][..], "--albedo must be in [0, 1]"),
        (
            &["--albedo", "0.5", "--method", "gtao"][..],
            "--albedo needs",
        ),
        (
            &[
                "--bent-normals",
                bent.to_str().unwrap(),
                "--ao-scale",
                "0.5",
            ][..],
            "full resolution",
        ),
        (
            &["--bent-normals", bent.to_str().unwrap(), "--method", "ssao"][..],
            "--bent-normals needs",
        ),
        (
            &["--bent-normals", bent.to_str().unwrap(), "--count-loads"][..],
            "--count-loads",
        ),
    ] {
        let o = run(&[&common[..], &["--out", out.to_str().unwrap()], args].concat());
        assert!(!o.status.success(), "{args:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
}

/// `animate --camera-step`: the scene static, the camera moving; the JSON has every level and
/// the median full voxelization beside the per-frame times.
#[test]
fn animate_with_a_camera_step_reports_the_full_voxelization() {
    let o = run(&[
        "animate",
        "--size",
        "32x32",
        "--frames",
        "4",
        "--uncached-frames",
        "2",
        "--levels",
        "2",
        "--grid-budget-mib",
        "1",
        "--camera-step",
        "0.4,0,-0.3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["frames"].as_array().unwrap().len(), 4);
    assert_eq!(json["grid"]["levels"].as_array().unwrap().len(), 2);
    let full = json["full_voxelize_ms"].as_f64().unwrap();
    assert!(full > 0.0, "{json}");
    let flicker = json["flicker"]["mean"].as_f64().unwrap();
    assert!((0.0..0.1).contains(&flicker), "{flicker}");
}

/// `--dynamic-share` moves that share of the objects each frame, and the JSON reports the
/// median CPU time of the module's recording calls; a share outside 0 to 1 is one line of error.
#[test]
fn animate_moves_a_share_of_the_objects_and_reports_the_recording_cpu_time() {
    let o = run(&[
        "animate",
        "--scene",
        "builtin:many",
        "--size",
        "32x32",
        "--frames",
        "3",
        "--uncached-frames",
        "0",
        "--dynamic-share",
        "0.5",
        "--validate",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cpu = json["record_cpu_ms"].as_f64().unwrap();
    assert!(cpu > 0.0 && cpu < 1000.0, "{json}");
    // With half the objects moving the slabs of every frame hold them: voxelize runs.
    let voxelize = json["median"]["voxelize"].as_f64().unwrap();
    assert!(voxelize > 0.0, "{json}");
    let bad = run(&[
        "animate",
        "--scene",
        "builtin:many",
        "--frames",
        "2",
        "--dynamic-share",
        "1.5",
    ]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("dynamic share"), "{err}");
}

/// `--thin-rule` picks the thin solids' voxelization and `--score` scores the image against the
/// exact volumetric reference: on thin-walls (walls R / 5 thick, 0.8 voxel at K = 4) the product
/// beats the paper's voxel centres (which leak: too light) and the faces (too dark), as the
/// table in docs/thin-solids.md says; every rule scores the same pixels.
#[test]
fn thin_rules_render_and_score_against_the_exact_reference() {
    let score = |rule: &str| {
        let out = tmp(&format!("thin-{rule}.png"));
        let o = run(&[
            "render",
            "--scene",
            "builtin:thin-walls",
            "--size",
            "48x48",
            "--frames",
            "1",
            "--thin-rule",
            rule,
            // The rules keep volume for the sphere, scored against the exact volumetric
            // reference.
            "--estimator",
            "sphere",
            "--score",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(out.exists());
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["thin_rule"], rule);
        assert_eq!(v["score"]["reference"], "exact volumetric");
        let walls_as_surfaces = v["surfaces"].as_array().unwrap().len();
        let s = &v["score"];
        let [mae, p99, bias] = ["mae", "p99", "bias"].map(|k| s[k].as_f64().unwrap());
        assert!(
            mae > 0.0 && mae < 0.2 && p99 >= mae && bias.abs() <= mae,
            "{rule}: {s}"
        );
        (s["pixels"].as_u64().unwrap(), mae, bias, walls_as_surfaces)
    };
    let (pixels, mae, bias, surfaces) = score("jittered-centres");
    let (centres_pixels, centres_mae, centres_bias, centres_surfaces) = score("voxel-centres");
    let (faces_pixels, faces_mae, faces_bias, faces_surfaces) = score("faces");
    assert!(pixels > 500 && pixels == centres_pixels && pixels == faces_pixels);
    assert!(
        mae < 0.5 * centres_mae && mae < 0.5 * faces_mae,
        "{mae} {centres_mae} {faces_mae}"
    );
    assert!(centres_bias > 0.01 && faces_bias < -0.01 && bias.abs() < 0.01);
    // The thin walls are drawn by the surface pass under the product and the faces' rule, and
    // parity-filled as solids under the voxel centres'.
    assert_eq!((surfaces, centres_surfaces, faces_surfaces), (4, 0, 4));

    let out = tmp("thin-text.png");
    let o = run(&[
        "render",
        "--scene",
        "builtin:thin-walls",
        "--size",
        "24x24",
        "--frames",
        "1",
        "--score",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("against the exact volumetric reference") && text.contains("MAE"),
        "{text}"
    );
}

/// `--estimator`, `--directions` and `--lattice-planes` on render, animate and compare: `--json`
/// names them (directions null for the sphere; the lattice planes by the estimator unless
/// given), and a direction count out of 1 to 64 is a one-line error.
#[test]
fn every_scene_command_takes_and_reports_the_estimator() {
    let out = tmp("estimator.png");
    let out = out.to_str().unwrap();
    let common = ["--size", "32x32", "--json"];
    let commands: [&[&str]; 3] = [
        &["render", "--frames", "1", "--out", out],
        &["animate", "--frames", "2"],
        &["compare", "--rounds", "1"],
    ];
    for command in commands {
        for (estimator, directions) in [("cosine", "7"), ("sphere", "7")] {
            let mut args = command.to_vec();
            args.extend(common);
            args.extend(["--estimator", estimator, "--directions", directions]);
            let o = run(&args);
            assert!(
                o.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
            assert_eq!(v["estimator"], estimator, "{args:?}");
            // The floor on a voxel face is the sphere's default, a centred grid the cosine's.
            if estimator == "cosine" {
                assert_eq!(v["directions"], 7, "{args:?}");
                assert_eq!(v["lattice_planes"], "centred", "{args:?}");
            } else {
                assert!(v["directions"].is_null(), "{args:?}");
                assert_eq!(v["lattice_planes"], "floor", "{args:?}");
            }
            // Told, either estimator takes either.
            let other = if estimator == "cosine" {
                "floor"
            } else {
                "centred"
            };
            args.extend(["--lattice-planes", other]);
            let o = run(&args);
            assert!(o.status.success(), "{args:?}");
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
            assert_eq!(v["lattice_planes"], other, "{args:?}");
        }
        for bad in ["0", "65"] {
            let mut args = command.to_vec();
            args.extend(common);
            args.extend(["--estimator", "cosine", "--directions", bad]);
            let o = run(&args);
            assert_eq!(o.status.code(), Some(2), "{args:?}");
            assert!(o.stdout.is_empty(), "{args:?}");
        }
    }
}

#[test]
fn open_world_scores_each_estimator_against_its_own_quantity() {
    let json = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["open-world", "--size", "32x32", "--frames", "1", "--json"];
        args.extend(extra);
        let o = run(&args);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).expect("JSON")
    };
    let cosine = json(&["--rays", "64"]);
    assert_eq!(cosine["estimator"], "cosine");
    assert_eq!(cosine["reference"], "ray-traced");
    assert_eq!(cosine["rays"], 64);
    let sphere = json(&["--estimator", "sphere"]);
    assert_eq!(sphere["reference"], "exact");
    assert!(sphere["rays"].is_null());
    for v in [&cosine, &sphere] {
        let e = v["rows"][0]["e_image"].as_f64().expect("e_image");
        assert!(e.is_finite() && e >= 0.0, "{v}");
        // E's denominator, the same for every method of the view.
        let occlusion = v["rows"][0]["reference_occlusion"]
            .as_f64()
            .expect("occlusion");
        assert!(occlusion > 0.0 && occlusion.is_finite(), "{v}");
        assert_eq!(
            v["rows"][1]["reference_occlusion"],
            v["rows"][0]["reference_occlusion"]
        );
    }
    // Against a reference of another quantity the same view scores differently.
    assert_ne!(cosine["rows"][0]["e_image"], sphere["rows"][0]["e_image"]);
    let o = run(&["open-world", "--size", "32x32", "--rays", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
}

/// The queries' CSV: checks the header and that every row has its ten fields, and returns
/// the rows' fields.
fn query_rows(csv: &str) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("x,y,z,nx,ny,nz,ao,bnx,bny,bnz"), "{csv}");
    lines
        .map(|l| {
            let fields: Vec<String> = l.split(',').map(str::to_string).collect();
            assert_eq!(fields.len(), 10, "{l}");
            fields
        })
        .collect()
}

/// Points of `builtin:default` for `--query-points`: a header, a comment, a blank line and
/// spaces around fields, then free space far above the scene, the floor's top away from the
/// objects, the box's centre, and the floor beside the torus (a normal of length 2).
const QUERY_POINTS: &str =
    "x,y,z,nx,ny,nz\n# default scene\n0, 50, 0\n\n  -3,0,-3, 0,1,0\n1.15,0.75,-0.85\n0.5,0,2.5,0,2,0\n";

/// `render --query-points`: the queries in the rendered frame, with both estimators, on a
/// single grid and on cascade levels; one CSV row per input row, in order.
#[test]
fn query_points_write_the_ao_and_bent_normals_at_world_points() {
    let points = tmp("query-points.csv");
    std::fs::write(&points, QUERY_POINTS).unwrap();
    let dir = std::env::temp_dir().join(format!("slicemap-ao-cli-query-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cascade = [
        "--levels",
        "2",
        "--grid-budget-mib",
        "1",
        "--radius",
        "0.25",
    ];
    for estimator in ["sphere", "cosine"] {
        for (what, extra) in [("single grid", &[][..]), ("cascades", &cascade[..])] {
            let out = dir.join(format!("{estimator}-{}.csv", extra.len()));
            let _ = std::fs::remove_file(&out);
            let mut args = vec![
                "render",
                "--size",
                "32x32",
                "--frames",
                "1",
                "--validate",
                "--json",
                "--estimator",
                estimator,
                "--query-points",
                points.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ];
            args.extend(extra);
            let case = format!("{estimator}, {what}");
            let o = run(&args);
            assert!(
                o.status.success(),
                "{case}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
            assert_eq!(json["query_points"], 4, "{case}");
            assert_eq!(json["estimator"], estimator, "{case}");
            let levels = json["grid"]["levels"].as_array().unwrap().len();
            assert_eq!(levels > 1, what == "cascades", "{case}: {levels} levels");
            let rows = query_rows(&std::fs::read_to_string(&out).unwrap());
            assert_eq!(rows.len(), 4, "{case}");
            let number = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("{case}: '{s}'")) };
            let inputs: [&[f64]; 4] = [
                &[0.0, 50.0, 0.0],
                &[-3.0, 0.0, -3.0, 0.0, 1.0, 0.0],
                &[1.15, 0.75, -0.85],
                &[0.5, 0.0, 2.5, 0.0, 2.0, 0.0],
            ];
            let mut ao = Vec::new();
            for (row, input) in rows.iter().zip(inputs) {
                // The input echoed, the normal and bent normal empty for point queries.
                for (k, field) in row[..6].iter().enumerate() {
                    match input.get(k) {
                        Some(v) => assert_eq!(number(field), *v, "{case}: {row:?}"),
                        None => assert!(field.is_empty(), "{case}: {row:?}"),
                    }
                }
                let a = number(&row[6]);
                assert!((0.0..=1.0).contains(&a), "{case}: AO {a}");
                ao.push(a);
                if input.len() == 3 {
                    assert!(row[7..].iter().all(|f| f.is_empty()), "{case}: {row:?}");
                } else {
                    let b: Vec<f64> = row[7..].iter().map(|f| number(f)).collect();
                    let length = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
                    assert!((length - 1.0).abs() < 1e-3, "{case}: bent normal {b:?}");
                }
            }
            assert_eq!(ao[0], 1.0, "{case}: free space reads 1");
            assert!(ao[1] > 0.95, "{case}: the open floor reads {}", ao[1]);
            assert!(ao[2] < 0.05, "{case}: inside the box reads {}", ao[2]);
            assert!(ao[3] < 0.9, "{case}: beside the torus reads {}", ao[3]);
            let floor_bent = number(&rows[1][8]);
            assert!(
                floor_bent > 0.9,
                "{case}: the open floor's bent normal is up"
            );
        }
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// `render --query-points` without `--out`: the CSV is all of stdout (the summary and the
/// validation line go to stderr).
#[test]
fn query_points_without_out_write_the_csv_to_stdout() {
    let points = tmp("query-stdout.csv");
    std::fs::write(&points, QUERY_POINTS).unwrap();
    let o = run(&[
        "render",
        "--size",
        "32x32",
        "--frames",
        "1",
        "--validate",
        "--query-points",
        points.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let rows = query_rows(std::str::from_utf8(&o.stdout).unwrap());
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0][6], "1", "free space reads 1");
    assert!(
        stderr.contains("validation: 0 errors, 0 warnings"),
        "{stderr}"
    );
}

/// Bad `--query-points` input: one line on stderr naming the problem (and the file and line
/// for a bad row), a non-zero exit code, and no output file.
#[test]
fn bad_query_points_fail_with_one_line_and_write_nothing() {
    let file = |name: &str, text: &str| {
        let path = tmp(name);
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let count = file("query-bad-count.csv", "x,y,z\n1,2,3\n1,2\n");
    let word = file("query-bad-word.csv", "1,2,3\n1,two,3\n");
    let nan = file("query-bad-nan.csv", "# points\n1,nan,3\n");
    let zero = file("query-bad-zero.csv", "1,2,3,0,0,0\n");
    let header_only = file("query-header-only.csv", "x,y,z\n# nothing\n\n");
    let good = file("query-good.csv", "0,50,0\n");
    let missing = tmp("query-missing.csv").to_str().unwrap().to_string();
    let csv_out = tmp("query-bad-out.csv");
    let png_out = tmp("query-bad-out.png");
    let (csv, png) = (csv_out.to_str().unwrap(), png_out.to_str().unwrap());
    let cases: Vec<(Vec<&str>, &str, Vec<&str>)> = vec![
        (
            vec!["--query-points", &count, "--out", csv],
            "expected 3 fields",
            vec![&count, ":3:"],
        ),
        (
            vec!["--query-points", &word, "--out", csv],
            "'two' is not a number",
            vec![&word, ":2:"],
        ),
        (
            vec!["--query-points", &nan, "--out", csv],
            "not a finite number",
            vec![&nan, ":2:"],
        ),
        (
            vec!["--query-points", &zero, "--out", csv],
            "normal nx,ny,nz is zero",
            vec![&zero, ":1:"],
        ),
        (
            vec!["--query-points", &header_only, "--out", csv],
            "no rows",
            vec![&header_only],
        ),
        (
            vec!["--query-points", &missing, "--out", csv],
            "cannot open",
            vec![&missing],
        ),
        (
            vec!["--query-points", &good, "--out", png],
            "must be a .csv file",
            vec![png],
        ),
        (
            vec!["--query-points", &good, "--out", csv, "--method", "gtao"],
            "--method volumetric",
            vec![],
        ),
        (
            vec!["--query-points", &good, "--out", csv, "--layout", "bytes"],
            "brick layout",
            vec![],
        ),
        (
            vec!["--query-points", &good, "--json"],
            "give --out FILE.csv",
            vec![],
        ),
    ];
    for (case, expected, named) in cases {
        let _ = std::fs::remove_file(&csv_out);
        let _ = std::fs::remove_file(&png_out);
        let mut args = vec!["render", "--size", "16x16", "--frames", "1"];
        args.extend(&case);
        let o = run(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{case:?} succeeded");
        assert!(o.status.code().is_some(), "{case:?} died of a signal");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{case:?}: not one line:\n{err}"
        );
        assert!(!err.contains("panicked"), "{case:?} panicked: {err}");
        assert!(err.contains(expected), "{case:?}: {err}");
        for name in named {
            assert!(err.contains(name), "{case:?} does not name {name}: {err}");
        }
        assert!(o.stdout.is_empty(), "{case:?} wrote to stdout");
        assert!(
            !csv_out.exists() && !png_out.exists(),
            "{case:?} wrote a file"
        );
    }
}
