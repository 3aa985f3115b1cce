//! Compiles the GLSL under `glsl/` to SPIR-V 1.6 (Vulkan 1.3) with `glslc`, shaderc's
//! command-line front end to glslang.
//!
//! Why an executable and not the shaderc crate: linking libshaderc needs per-platform link
//! settings (Debian's library leaves glslang's symbols undefined), which Cargo only takes from
//! the `.cargo/config.toml` of the folder it runs in, never from a dependency's; a crate that
//! depended on this one failed to link. Running `glslc` needs nothing but the program.
//!
//! Where `glslc` comes from: `$SLICEMAP_AO_GLSLC` when set, else `$VULKAN_SDK/bin/glslc` when
//! that exists, else `glslc` on `PATH` (Debian and Ubuntu: package `glslc`; Fedora: `glslc`;
//! Arch and Homebrew: `shaderc`; Windows and macOS: the LunarG Vulkan SDK).
//!
//! A shader that does not compile fails the build with glslc's message. Shaders whose resource
//! count depends on the grid are compiled once per variant with a preprocessor define (see
//! `VARIANTS`). `glsl/tooling/` (the standalone host's and the baselines' shaders) is compiled
//! only with the `tooling` feature. `glsl/examples/` (the examples' own shaders) is compiled
//! into `OUT_DIR/<file with . as _>.spv` files only, outside the generated `shaders.rs`: the
//! examples include them themselves.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Slab attachment counts of the voxelizers' fragment shaders (one RGBA32UI per 128 slices).
const ATTACHMENT_COUNTS: &[u32] = &[1, 2, 3, 4, 5, 6, 7, 8];

/// (file, macro name, values): one SPIR-V module per value.
const VARIANTS: &[(&str, &str, &[u32])] = &[
    ("voxelize.frag", "ATTACHMENTS", ATTACHMENT_COUNTS),
    ("voxelize_surface.frag", "ATTACHMENTS", ATTACHMENT_COUNTS),
    // The load counter writes a storage buffer from the fragment stage, which needs the
    // fragmentStoresAndAtomics feature even where a specialization constant leaves the code
    // dead: the instrumented AO shaders are modules of their own.
    ("ao.frag", "COUNT_LOADS", &[0, 1]),
    ("ao_bytes.frag", "COUNT_LOADS", &[0, 1]),
    // Storage images are written through a format qualifier (r8 or r16), so that hosts need
    // not enable shaderStorageImageWriteWithoutFormat.
    ("upsample.comp", "R16", &[0, 1]),
];

/// Preprocessor defines: (macro name, value).
type Defines = &'static [(&'static str, u32)];

/// (constant, file, defines): one more SPIR-V module of a shader with several defines. The AO
/// shader with bent normals is a module of its own, so that hosts that do not ask for them run
/// the very module they ran before (no second output, no dead code).
const COMBINED: &[(&str, &str, Defines)] = &[
    (
        "AO_FRAG_BENT_NORMALS",
        "ao.frag",
        &[("COUNT_LOADS", 0), ("BENT_NORMALS", 1)],
    ),
    // The cosine estimator: plain, instrumented, with bent normals.
    (
        "AO_FRAG_COSINE",
        "ao.frag",
        &[("COUNT_LOADS", 0), ("COSINE", 1)],
    ),
    (
        "AO_FRAG_COSINE_COUNTING_LOADS",
        "ao.frag",
        &[("COUNT_LOADS", 1), ("COSINE", 1)],
    ),
    (
        "AO_FRAG_COSINE_BENT_NORMALS",
        "ao.frag",
        &[("COUNT_LOADS", 0), ("BENT_NORMALS", 1), ("COSINE", 1)],
    ),
];

/// One glslc run: a shader, its defines, the constant it becomes (its SPIR-V is
/// `OUT_DIR/<const_name>.spv`).
struct Job {
    path: PathBuf,
    defines: Vec<(&'static str, u32)>,
    const_name: String,
}

fn glslc() -> PathBuf {
    if let Some(p) = std::env::var_os("SLICEMAP_AO_GLSLC") {
        return PathBuf::from(p);
    }
    if let Some(sdk) = std::env::var_os("VULKAN_SDK") {
        let p = Path::new(&sdk).join("bin").join("glslc");
        if p.exists() || p.with_extension("exe").exists() {
            return p;
        }
    }
    PathBuf::from("glslc")
}

fn shaders_in(dir: &Path) -> Vec<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| fail(&format!("{}: {e}", dir.display())))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("vert" | "frag" | "comp")
            )
        })
        .collect();
    entries.sort();
    entries
}

fn fail(message: &str) -> ! {
    eprintln!("error: {message}");
    println!(
        "cargo:warning={}",
        message.lines().next().unwrap_or(message)
    );
    std::process::exit(1);
}

fn main() {
    let glsl = Path::new("glsl");
    println!("cargo:rerun-if-changed=glsl");
    println!("cargo:rerun-if-env-changed=SLICEMAP_AO_GLSLC");
    println!("cargo:rerun-if-env-changed=VULKAN_SDK");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let compiler = glslc();

    let mut dirs = vec![glsl.to_path_buf()];
    if std::env::var_os("CARGO_FEATURE_TOOLING").is_some() {
        dirs.push(glsl.join("tooling"));
    }
    let mut jobs = Vec::new();
    let mut arrays = Vec::new();
    for path in dirs.iter().flat_map(|d| shaders_in(d)) {
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        let base = file.replace('.', "_").to_uppercase();
        match VARIANTS.iter().find(|v| v.0 == file) {
            Some((_, name, values)) => {
                let names: Vec<String> = values.iter().map(|v| format!("{base}_{v}")).collect();
                for (v, const_name) in values.iter().zip(&names) {
                    jobs.push(Job {
                        path: path.clone(),
                        defines: vec![(*name, *v)],
                        const_name: const_name.clone(),
                    });
                }
                arrays.push((base, names));
            }
            None => jobs.push(Job {
                path: path.clone(),
                defines: Vec::new(),
                const_name: base,
            }),
        }
        for (const_name, _, defines) in COMBINED.iter().filter(|c| c.1 == file) {
            jobs.push(Job {
                path: path.clone(),
                defines: defines.to_vec(),
                const_name: const_name.to_string(),
            });
        }
    }

    // The examples' shaders: SPIR-V files named after the shader (`core_gbuffer_vert.spv`),
    // not constants of the library.
    let example_jobs: Vec<Job> = shaders_in(&glsl.join("examples"))
        .into_iter()
        .map(|path| Job {
            const_name: path
                .file_name()
                .unwrap()
                .to_string_lossy()
                .replace('.', "_"),
            path,
            defines: Vec::new(),
        })
        .collect();

    // Shaders compile independently: one thread each (glslc is a process per shader anyway).
    let results: Vec<Result<(), String>> = std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .iter()
            .chain(&example_jobs)
            .map(|job| s.spawn(|| compile(&compiler, glsl, job, &out)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("a compile thread panicked".into()))
            })
            .collect()
    });
    let errors: Vec<String> = results.into_iter().filter_map(|r| r.err()).collect();
    if !errors.is_empty() {
        fail(&errors.join("\n"));
    }

    let mut generated = String::from("// Generated by build.rs from glsl/. Do not edit.\n");
    for job in &jobs {
        let spv = out.join(format!("{}.spv", job.const_name));
        writeln!(
            generated,
            "pub const {}: &[u8] = include_bytes!({:?});",
            job.const_name,
            spv.display()
        )
        .unwrap();
    }
    for (base, names) in arrays {
        writeln!(
            generated,
            "pub const {base}: [&[u8]; {}] = [{}];",
            names.len(),
            names.join(", ")
        )
        .unwrap();
    }
    std::fs::write(out.join("shaders.rs"), generated)
        .unwrap_or_else(|e| fail(&format!("writing shaders.rs: {e}")));
}

/// Runs glslc on one shader: Vulkan 1.3 (SPIR-V 1.6), optimized for performance, warnings as
/// errors, includes from the shader's folder, `glsl/` and `glsl/include/`.
fn compile(compiler: &Path, glsl: &Path, job: &Job, out: &Path) -> Result<(), String> {
    let spv = out.join(format!("{}.spv", job.const_name));
    let mut cmd = Command::new(compiler);
    cmd.arg("--target-env=vulkan1.3")
        .arg("-O")
        .arg("-Werror")
        .arg("-I")
        .arg(glsl)
        .arg("-I")
        .arg(glsl.join("include"));
    if let Some(dir) = job.path.parent() {
        cmd.arg("-I").arg(dir);
    }
    for (name, value) in &job.defines {
        cmd.arg(format!("-D{name}={value}"));
    }
    cmd.arg("-o").arg(&spv).arg(&job.path);
    let output = cmd.output().map_err(|e| {
        format!(
            "could not run {} ({e}): slicemap-ao compiles its GLSL with glslc, shaderc's compiler; install it (Debian/Ubuntu/Fedora: package glslc; Arch, Homebrew: shaderc; Windows, macOS: the Vulkan SDK) or set SLICEMAP_AO_GLSLC to its path",
            compiler.display()
        )
    })?;
    if !output.status.success() {
        return Err(format!(
            "shader {} failed to compile ({}):\n{}{}",
            job.path.display(),
            output.status,
            String::from_utf8_lossy(&output.stderr),
            String::from_utf8_lossy(&output.stdout)
        ));
    }
    Ok(())
}
