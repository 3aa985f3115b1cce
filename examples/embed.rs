//! A minimal host engine embedding slicemap-ao (see `host/mod.rs`): its own device, allocator
//! and reversed-Z G-buffer, two frames in flight, three seconds of frames at 60 per second,
//! every 60th frame's AO written to PNG.
//!
//! `cargo run --release --example embed [-- --validate] [OUT_DIR]`

mod host;

use slicemap_ao::Pass;

fn main() {
    let validate = std::env::args().any(|a| a == "--validate");
    let dir = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .unwrap_or_else(|| "embed-out".into());
    let dir = std::path::PathBuf::from(dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("error: {}: {e}", dir.display());
        std::process::exit(1);
    }
    let config = host::HostConfig {
        validate,
        frames: 180,
        frames_in_flight: 2,
        width: 256,
        height: 256,
        png: Some((60, dir)),
    };
    match host::run(&config) {
        Ok(report) => {
            for p in [Pass::Voxelize, Pass::Repack, Pass::Ao] {
                if let Some(ms) = host::median(&report.timings, p) {
                    println!(
                        "{p:?}: {ms:.3} ms (median over {} frames)",
                        report.timings.len()
                    );
                }
            }
            for p in &report.pngs {
                println!("wrote {}", p.display());
            }
            if let Some(log) = &report.validation {
                let c = log.counts();
                println!("validation: {} errors, {} warnings", c.errors, c.warnings);
                for m in log.messages().iter().take(8) {
                    eprintln!("validation: [{}] {}", m.id_name, m.text);
                }
                if c.errors + c.warnings > 0 {
                    std::process::exit(3);
                }
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
