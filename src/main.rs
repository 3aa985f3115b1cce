//! The `slicemap-ao` command line: one host of the library among others.

use anyhow::{anyhow, bail, Context as _, Result};
use clap::{Parser, Subcommand};
use glam::DVec3;
use slicemap_ao::gtao::GtaoParams;
use slicemap_ao::report::{self, ReportPlan};
use slicemap_ao::ssao::SsaoParams;
use slicemap_ao::vk::validation::ValidationCounts;
use slicemap_ao::vk::{Context, ContextDesc};
use slicemap_ao::{Camera, Method, Pass, Scene, Settings, SlicemapAo};

use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "slicemap-ao",
    version,
    about = "Ambient occlusion from a solid slicemap (Cox and Kautz), in Vulkan"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render the AO of a scene to a 16-bit grayscale PNG (65535 = unoccluded).
    Render(RenderArgs),
    /// Sweep every method's cost parameters over the built-in scenes and write the error
    /// against GPU time: report.csv, report.md, error_vs_time.png and a PNG per scene.
    Report(ReportArgs),
}

#[derive(clap::Args)]
struct ReportArgs {
    /// Tiny images and a few configurations (minutes on lavapipe).
    #[arg(long)]
    quick: bool,
    /// Output directory (created if missing).
    #[arg(long, default_value = "report")]
    out: PathBuf,
    /// Run under VK_LAYER_KHRONOS_validation; any message fails the run (exit code 3).
    #[arg(long)]
    validate: bool,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// An OBJ file (each `o` a closed solid) or builtin:NAME (default, plane, wall).
    #[arg(long, default_value = "builtin:default")]
    scene: String,
    /// Camera position, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    eye: Option<DVec3>,
    /// Point the camera looks at, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    target: Option<DVec3>,
    /// Camera up direction, X,Y,Z (default: the scene's).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    up: Option<DVec3>,
    /// Vertical field of view in degrees (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    fovy: Option<f64>,
    /// Image size, WxH.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: (u32, u32),
    /// Tangent-sphere radius R in world units (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    radius: Option<f64>,
    /// Voxels per radius K: the voxel edge is R / K.
    #[arg(long, default_value_t = 4.0, allow_hyphen_values = true)]
    voxels_per_radius: f64,
    /// AO method: the slicemap's tangent sphere, or a screen-space baseline on the same
    /// G-buffer.
    #[arg(long, value_enum, default_value_t = MethodArg::Volumetric)]
    method: MethodArg,
    /// SSAO kernel samples per pixel.
    #[arg(long, default_value_t = SsaoParams::default().samples)]
    ssao_samples: u32,
    /// GTAO slices (screen-space directions) per pixel.
    #[arg(long, default_value_t = GtaoParams::default().slices)]
    gtao_slices: u32,
    /// GTAO depth samples per side of each slice.
    #[arg(long, default_value_t = GtaoParams::default().steps)]
    gtao_steps: u32,
    /// Output PNG.
    #[arg(long, default_value = "ao.png")]
    out: PathBuf,
    /// Run under VK_LAYER_KHRONOS_validation with synchronization validation; any message
    /// fails the run.
    #[arg(long)]
    validate: bool,
    /// Print one JSON object on stdout instead of the text summary.
    #[arg(long)]
    json: bool,
    /// Timed frames after two warm-up frames (lavapipe compiles pipelines on first use);
    /// per-pass timings are the median over them.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    frames: u32,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Volumetric,
    Ssao,
    Gtao,
}

impl RenderArgs {
    fn method(&self) -> Method {
        match self.method {
            MethodArg::Volumetric => Method::Volumetric,
            MethodArg::Ssao => Method::Ssao(SsaoParams {
                samples: self.ssao_samples,
            }),
            MethodArg::Gtao => Method::Gtao(GtaoParams {
                slices: self.gtao_slices,
                steps: self.gtao_steps,
            }),
        }
    }
}

fn parse_vec3(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|c| c.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected X,Y,Z, got '{s}'"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(DVec3::new(*x, *y, *z)),
        [_, _, _] => Err(format!("coordinates must be finite, got '{s}'")),
        _ => Err(format!(
            "expected three comma-separated numbers X,Y,Z, got '{s}'"
        )),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got '{s}'"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("expected WxH with positive integers, got '{s}'"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("expected WxH with positive integers, got '{s}'"))?;
    if w == 0 || h == 0 {
        return Err(format!("image size must be at least 1x1, got '{s}'"));
    }
    Ok((w, h))
}

fn main() {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e)
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) =>
        {
            let _ = e.print();
            return;
        }
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            std::process::exit(2);
        }
        Err(e) => {
            // One line: clap's first line, without its usage block.
            let text = e.render().to_string();
            eprintln!("{}", text.lines().next().unwrap_or("error: bad arguments"));
            std::process::exit(2);
        }
    };
    let code = match cli.command {
        Command::Render(args) => render(&args),
        Command::Report(args) => report(&args),
    };
    let code = match code {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            1
        }
    };
    std::process::exit(code);
}

/// Returns the exit code: 0, or 3 when validation reported anything.
fn render(args: &RenderArgs) -> Result<i32> {
    let scene = Scene::from_arg(&args.scene)?;
    let d = scene.defaults;
    let camera = Camera {
        eye: args.eye.unwrap_or(d.eye),
        target: args.target.unwrap_or(d.target),
        up: args.up.unwrap_or(d.up),
        fovy_degrees: args.fovy.unwrap_or(d.fovy_degrees),
    };
    camera.validate()?;
    let radius = args.radius.unwrap_or(d.radius);
    if !(radius.is_finite() && radius > 0.0) {
        bail!("--radius must be a positive number, got {radius}");
    }
    let method = args.method();
    method.validate()?;
    check_output_path(&args.out)?;
    let settings = Settings {
        radius,
        voxels_per_radius: args.voxels_per_radius,
        width: args.size.0,
        height: args.size.1,
    };

    let ctx = Context::new(&ContextDesc {
        validate: args.validate,
    })?;
    let log = ctx.validation();
    let device = ctx.device_name();
    let (ao, timings, grid) = {
        let renderer = SlicemapAo::with_method(&ctx, &scene, settings, method)?;
        let (ao, timings) = report::measure(&renderer, &camera, args.frames)?;
        (ao, timings, renderer.grid)
    };
    // Everything is destroyed before the counts are read: leaks are reported at device
    // destruction.
    drop(ctx);
    let counts = log.as_ref().map(|l| l.counts()).unwrap_or_default();
    write_png(&args.out, settings.width, settings.height, &ao)?;

    if args.json {
        let passes: serde_json::Map<String, serde_json::Value> = Pass::ALL
            .iter()
            .map(|p| (p.name().to_string(), timings.get(*p).into()))
            .collect();
        let json = serde_json::json!({
            "method": method.name(),
            "passes": passes,
            "grid": {
                "dims": grid.dims,
                "voxel": grid.voxel,
                "depth_axis": grid.depth_axis_name(),
                "attachments": grid.attachments(),
            },
            "validation": { "errors": counts.errors, "warnings": counts.warnings },
        });
        println!("{json}");
    } else {
        println!(
            "{} ({}) on {device}: {}x{} pixels, grid {}x{}x{} voxels of {:.4} (depth {}, {} attachment{})",
            args.scene,
            method.name(),
            settings.width,
            settings.height,
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            grid.voxel,
            grid.depth_axis_name(),
            grid.attachments(),
            if grid.attachments() == 1 { "" } else { "s" }
        );
        for p in Pass::ALL {
            println!("  {:<9} {:8.3} ms", p.name(), timings.get(p));
        }
        println!("  {:<9} {:8.3} ms", "total", timings.total());
        if args.validate {
            println!(
                "validation: {} errors, {} warnings",
                counts.errors, counts.warnings
            );
        }
        println!("wrote {}", args.out.display());
    }
    Ok(report_validation(log.as_deref(), counts))
}

/// Returns the exit code: 0, or 3 when validation reported anything.
fn report(args: &ReportArgs) -> Result<i32> {
    report::prepare_output(&args.out)?;
    let plan = if args.quick {
        ReportPlan::quick()
    } else {
        ReportPlan::full()
    };
    let ctx = Context::new(&ContextDesc {
        validate: args.validate,
    })?;
    let log = ctx.validation();
    let data = report::run(&ctx, &plan, true)?;
    drop(ctx);
    let counts = log.as_ref().map(|l| l.counts()).unwrap_or_default();
    let written = report::write(&data, &args.out)?;
    print!("{}", report::pareto_summary(&data));
    println!(
        "{} configurations x {} scenes on {} in {:.1} s; wrote {} files to {}",
        data.rows.len() / plan.scenes.len().max(1),
        plan.scenes.len(),
        data.device,
        data.seconds,
        written.len(),
        args.out.display()
    );
    Ok(report_validation(log.as_deref(), counts))
}

fn report_validation(
    log: Option<&slicemap_ao::vk::validation::ValidationLog>,
    counts: ValidationCounts,
) -> i32 {
    let Some(log) = log else { return 0 };
    for m in log.messages() {
        eprintln!("validation: [{}] {}", m.id_name, m.text);
    }
    if counts.errors + counts.warnings > 0 {
        3
    } else {
        0
    }
}

/// Fails before any rendering when the output cannot be written where asked.
fn check_output_path(out: &Path) -> Result<()> {
    if out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.eq_ignore_ascii_case("png"))
        != Some(true)
    {
        bail!("--out {}: the output must be a .png file", out.display());
    }
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        bail!(
            "--out {}: directory {} does not exist",
            out.display(),
            dir.display()
        );
    }
    if out.is_dir() {
        bail!("--out {}: is a directory", out.display());
    }
    Ok(())
}

/// Writes a 16-bit grayscale PNG through a temporary file renamed into place, so that no
/// half-written file is ever at `out`.
fn write_png(out: &Path, width: u32, height: u32, ao: &[f32]) -> Result<()> {
    let pixels: Vec<u16> = ao
        .iter()
        .map(|a| (a.clamp(0.0, 1.0) * 65535.0).round() as u16)
        .collect();
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(width, height, pixels)
        .ok_or_else(|| anyhow!("internal: image size mismatch"))?;
    let tmp = out.with_extension(format!("png.tmp{}", std::process::id()));
    let result = img
        .save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(anyhow::Error::from)
        .and_then(|_| std::fs::rename(&tmp, out).map_err(anyhow::Error::from));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", out.display()));
    }
    Ok(())
}
