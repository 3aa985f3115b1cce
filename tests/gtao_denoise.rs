//! XeGTAO's spatial denoiser after GTAO: the GPU's output against a CPU transcription of
//! XeGTAO_CalculateEdges and XeGTAO_Denoise applied to the GPU's own undenoised AO, and its
//! effect on the error against the ray-traced reference.

mod common;

use common::validated;
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::reference::ao::{references, ReferenceOptions};
use slicemap_ao::tooling::report::error_stats;
use slicemap_ao::tooling::{Camera, Method, Scene, Settings, SlicemapAo};
use slicemap_ao::Pass;

const SIZE: u32 = 64;

/// (AO, depth, denoise ms) of GTAO `slices` x `steps` with `denoise_passes`.
fn render(
    scene: &Scene,
    slices: u32,
    steps: u32,
    denoise_passes: u32,
) -> (Vec<f32>, Vec<f32>, f64) {
    let method = Method::Gtao(GtaoParams {
        slices,
        steps,
        denoise_passes,
    });
    let settings = Settings {
        radius: scene.defaults.radius,
        voxels_per_radius: 4.0,
        width: SIZE,
        height: SIZE,
    };
    validated(|ctx| {
        let mut r = SlicemapAo::with_method(ctx, scene, settings, method).unwrap();
        // Two frames: the second rewrites the denoiser's images after the first read them.
        r.render(&Camera::of_scene(scene)).unwrap();
        let (ao, depth, t) = r.render_with_depth(&Camera::of_scene(scene)).unwrap();
        assert_eq!(t.get(Pass::Denoise).is_some(), denoise_passes > 0);
        (ao, depth, t.ms(Pass::Denoise))
    })
}

/// XeGTAO_CalculateEdges then XeGTAO_PackEdges / UnpackEdges: left, right, top, bottom.
fn edges(view_z: &dyn Fn(i64, i64) -> f32, i: i64, j: i64) -> [f32; 4] {
    let c = view_z(i, j);
    let mut e = [
        view_z(i - 1, j) - c,
        view_z(i + 1, j) - c,
        view_z(i, j - 1) - c,
        view_z(i, j + 1) - c,
    ];
    let slope_lr = (e[1] - e[0]) * 0.5;
    let slope_tb = (e[3] - e[2]) * 0.5;
    let adjusted = [
        e[0] + slope_lr,
        e[1] - slope_lr,
        e[2] + slope_tb,
        e[3] - slope_tb,
    ];
    for k in 0..4 {
        let d = e[k].abs().min(adjusted[k].abs());
        e[k] = ((1.25 - d / (c * 0.011)).clamp(0.0, 1.0) * 2.9).round() / 3.0;
    }
    e
}

/// XeGTAO_Denoise's final pass (blur beta 1.2) at pixel (i, j), reads clamped to the image.
fn denoise(raw: &[f32], view_z: &dyn Fn(i64, i64) -> f32, i: i64, j: i64) -> f32 {
    let n = SIZE as i64;
    let at = |i: i64, j: i64| raw[(j.clamp(0, n - 1) * n + i.clamp(0, n - 1)) as usize];
    let e = |i: i64, j: i64| edges(view_z, i.clamp(0, n - 1), j.clamp(0, n - 1));
    let (l, r, t, b) = (e(i - 1, j), e(i + 1, j), e(i, j - 1), e(i, j + 1));
    let mut c = e(i, j);
    let mirror = [l[1], r[0], t[3], b[2]];
    for k in 0..4 {
        c[k] *= mirror[k];
    }
    let edginess = (4.0 - 2.5 - c.iter().sum::<f32>()).clamp(0.0, 1.0) / (4.0 - 2.5) * 0.5;
    c = c.map(|x| (x + edginess).clamp(0.0, 1.0));
    let diagonal = 0.85 * 0.5;
    let tl = diagonal * (c[0] * l[2] + c[2] * t[0]);
    let tr = diagonal * (c[2] * t[1] + c[1] * r[2]);
    let bl = diagonal * (c[3] * b[0] + c[0] * l[3]);
    let br = diagonal * (c[1] * r[3] + c[3] * b[1]);
    let samples = [
        (at(i, j), 1.2),
        (at(i - 1, j), c[0]),
        (at(i + 1, j), c[1]),
        (at(i, j - 1), c[2]),
        (at(i, j + 1), c[3]),
        (at(i - 1, j - 1), tl),
        (at(i + 1, j - 1), tr),
        (at(i - 1, j + 1), bl),
        (at(i + 1, j + 1), br),
    ];
    let weight: f32 = samples.iter().map(|s| s.1).sum();
    samples.iter().map(|s| s.0 * s.1).sum::<f32>() / weight
}

#[test]
fn the_denoiser_is_xegtaos_filter_over_the_raw_ao() {
    let scene = Scene::builtin("default").unwrap();
    let (raw, depth, _) = render(&scene, 3, 3, 0);
    let (denoised, depth_again, ms) = render(&scene, 3, 3, 1);
    assert_eq!(depth, depth_again);
    assert!(ms > 0.0);
    let camera = Camera::of_scene(&scene);
    let near = camera.near_plane(&scene.bounds()) as f32;
    let n = SIZE as i64;
    // The view distance the shaders reconstruct (reversed Z, infinite far); sky is far away.
    let view_z = |i: i64, j: i64| {
        let d = depth[(j.clamp(0, n - 1) * n + i.clamp(0, n - 1)) as usize];
        if d > 0.0 {
            near / d
        } else {
            1e30
        }
    };
    let (mut geometry, mut off, mut worst, mut changed) = (0, 0, 0.0f32, 0);
    for j in 0..n {
        for i in 0..n {
            let p = (j * n + i) as usize;
            if depth[p] <= 0.0 {
                assert_eq!(denoised[p], 1.0, "sky at ({i}, {j})");
                continue;
            }
            geometry += 1;
            let expected = denoise(&raw, &view_z, i, j);
            let d = (denoised[p] - expected).abs();
            worst = worst.max(d);
            // Two R16 steps: the raw AO, and the output, are stored in 16 bits.
            off += (d > 2.0 / 65535.0) as usize;
            changed += (denoised[p] != raw[p]) as usize;
            // A weighted mean: within the 3 x 3 neighbourhood's range, whatever the edges.
            let neighbours = (-1..=1).flat_map(|dj| (-1..=1).map(move |di| (i + di, j + dj)));
            let (lo, hi) = neighbours.fold((f32::MAX, f32::MIN), |(lo, hi), (x, y)| {
                let v = raw[(y.clamp(0, n - 1) * n + x.clamp(0, n - 1)) as usize];
                (lo.min(v), hi.max(v))
            });
            let step = 1.0 / 65535.0;
            assert!(
                denoised[p] >= lo - step && denoised[p] <= hi + step,
                "({i}, {j}): {} outside [{lo}, {hi}]",
                denoised[p]
            );
        }
    }
    eprintln!("denoiser vs CPU XeGTAO filter: {geometry} pixels, {off} off by more than 2 R16 steps (worst {worst:.2e}), {changed} changed by the filter; {ms:.3} ms");
    assert!(
        changed > geometry / 2,
        "the filter changed {changed} pixels"
    );
    // An edge weight is quantized to thirds: a depth difference within f32 rounding of a step
    // boundary may land on the other side on the GPU, so a few pixels may differ more
    // (measured: none of 2562).
    assert!(off * 100 <= geometry, "{off} of {geometry} pixels off");
}

#[test]
fn the_denoiser_lowers_gtaos_error() {
    let scene = Scene::builtin("default").unwrap();
    let options = ReferenceOptions::default();
    let refs = references(
        &scene,
        &Camera::of_scene(&scene),
        SIZE,
        SIZE,
        scene.defaults.radius,
        &options,
    )
    .unwrap();
    for (slices, steps) in [(1, 2), (3, 3)] {
        let [raw, denoised] = [0, 1].map(|passes| {
            let ao = render(&scene, slices, steps, passes).0;
            error_stats(&ao, &refs.ray_traced, &refs.silhouette).unwrap()
        });
        eprintln!(
            "gtao {slices}x{steps} vs ray-traced: MAE {:.4} -> {:.4} denoised, RMSE {:.4} -> {:.4}",
            raw.mae, denoised.mae, raw.rmse, denoised.rmse
        );
        assert!(
            denoised.rmse < raw.rmse,
            "{slices}x{steps}: RMSE {} -> {}",
            raw.rmse,
            denoised.rmse
        );
        assert!(
            denoised.mae < raw.mae,
            "{slices}x{steps}: MAE {} -> {}",
            raw.mae,
            denoised.mae
        );
    }
}
