//! The embedding host of `examples/embed.rs`, run under validation with synchronization
//! validation: 60 frames, two in flight, its own device, allocator and G-buffer.

mod common;
#[path = "../examples/host/mod.rs"]
mod host;

use slicemap_ao::Pass;

#[test]
fn host_with_two_frames_in_flight_is_clean_for_60_frames() {
    let dir = std::env::temp_dir().join(format!("slicemap-ao-embed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = host::HostConfig {
        validate: true,
        frames: 60,
        frames_in_flight: 2,
        width: 64,
        height: 48,
        png: Some((20, dir.clone())),
    };
    let report = host::run(&config).expect("the host runs");
    common::assert_clean(report.validation.as_ref().expect("validation was on"));

    // Every frame's timings were read a frame later, without waiting on the GPU.
    assert_eq!(report.timings.len(), 60);
    for (f, t) in report.timings.iter().enumerate() {
        for pass in [Pass::Voxelize, Pass::Repack, Pass::Ao] {
            let ms = t
                .get(pass)
                .unwrap_or_else(|| panic!("frame {f}: no {pass:?} timing"));
            assert!(ms > 0.0 && ms.is_finite());
        }
    }
    assert_eq!(report.pngs.len(), 3);
    assert!(report.pngs.iter().all(|p| p.is_file()));
    // The movers move: the AO changes between the frames written.
    let m = &report.png_means;
    assert!(
        (m[0] - m[1]).abs() > 1e-5 || (m[1] - m[2]).abs() > 1e-5,
        "AO did not change: {m:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
