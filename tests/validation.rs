//! Validation is clean over several frames (the hazard test that proves synchronization
//! validation is on lives in `src/tooling/host/tests.rs`: it needs a test-only hook); timestamps are sane; the tool is clean
//! when the layer is injected from outside.

mod common;

use common::validated;
use slicemap_ao::tooling::baselines::gtao::GtaoParams;
use slicemap_ao::tooling::{Camera, Method, Scene, Settings, SlicemapAo};
use slicemap_ao::Pass;

fn default_scene() -> (Scene, Camera, Settings) {
    let s = Scene::builtin("default").unwrap();
    let d = s.defaults;
    let camera = d.camera();
    let settings = Settings {
        radius: d.radius,
        voxels_per_radius: 4.0,
        width: 64,
        height: 48,
    };
    (s, camera, settings)
}

#[test]
fn several_frames_are_clean_and_timestamps_ordered() {
    let (scene, camera, settings) = default_scene();
    // The volumetric method records every pass but the denoiser; GTAO as it ships records the
    // G-buffer, its main pass (as the AO) and its denoiser.
    let gtao = Method::Gtao(GtaoParams::default());
    let cases = [
        (
            Method::Volumetric,
            &[Pass::Voxelize, Pass::Repack, Pass::GBuffer, Pass::Ao][..],
        ),
        (gtao, &[Pass::GBuffer, Pass::Ao, Pass::Denoise][..]),
    ];
    validated(|ctx| {
        for (method, recorded) in cases {
            let mut r = SlicemapAo::with_method(ctx, &scene, settings, method).unwrap();
            for frame in 0..3 {
                let (ao, t) = r.render(&camera).unwrap();
                assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
                assert!(
                    ao.iter().any(|a| *a < 0.9),
                    "the default scene has occlusion somewhere"
                );
                let mut previous: Option<(u64, u64)> = None;
                for pass in Pass::ALL {
                    let i = pass as usize;
                    if !recorded.contains(&pass) {
                        assert_eq!(t.ticks[i], None, "{method:?}: {pass:?} not recorded");
                        continue;
                    }
                    let (begin, end) = t.ticks[i].expect("every recorded pass has timestamps");
                    assert!(
                        end > begin,
                        "frame {frame}, pass {i}: end {end} not after begin {begin}"
                    );
                    let ms = t.millis[i].expect("every recorded pass is timed");
                    assert!(ms > 0.0 && ms.is_finite());
                    if let Some((pb, pe)) = previous {
                        assert!(
                            begin >= pb && end >= pe,
                            "frame {frame}: pass {i} out of order"
                        );
                    }
                    previous = Some((begin, end));
                }
            }
        }
    });
}

#[test]
fn cli_is_clean_with_the_layer_injected_from_outside() {
    let dir = std::env::temp_dir().join(format!("slicemap-ao-layer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("validation.log");
    let _ = std::fs::remove_file(&log);
    std::fs::write(
        dir.join("vk_layer_settings.txt"),
        format!(
            "khronos_validation.debug_action = VK_DBG_LAYER_ACTION_LOG_MSG\n\
             khronos_validation.log_filename = {}\n\
             khronos_validation.report_flags = error,warn\n\
             khronos_validation.enables = VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT,VK_VALIDATION_FEATURE_ENABLE_BEST_PRACTICES_EXT\n",
            log.display()
        ),
    )
    .unwrap();
    let out = dir.join("ao.png");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_slicemap-ao"))
        .args(["render", "--size", "64x64", "--frames", "2", "--out"])
        .arg(&out)
        .env("VK_INSTANCE_LAYERS", "VK_LAYER_KHRONOS_validation")
        .env("VK_LAYER_SETTINGS_PATH", &dir)
        .status()
        .unwrap();
    assert!(status.success());
    assert!(out.is_file());
    // The layer creates its log when it loads: its presence proves the injection took effect.
    let text =
        std::fs::read_to_string(&log).expect("the injected layer wrote no log: it did not load");
    let allowed = slicemap_ao::ALLOW_LIST;
    let bad: Vec<&str> = text
        .lines()
        .filter(|l| {
            l.contains("Validation Error")
                || l.contains("Validation Warning")
                || l.contains("Validation Performance Warning")
        })
        .filter(|l| !allowed.iter().any(|(id, _)| l.contains(id)))
        .collect();
    assert!(
        bad.is_empty(),
        "injected validation reported:\n{}",
        bad.join("\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
