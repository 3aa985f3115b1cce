#!/usr/bin/env bash
# Builds, in a temporary folder, a crate that depends on slicemap-ao by path with
# default-features = false, as a host engine would: no .cargo/config.toml of ours, only the
# packages scripts/setup.sh installs. Fails when it does not build, or when a tooling crate
# (CLI, plots, progress bars, BVH, thread pool, OBJ, glTF, PNG) reaches the host's dependency tree;
# then compiles a host shader that includes the query GLSL from slicemap_ao::GLSL_INCLUDE_DIR.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/host/src"
cat > "$tmp/host/Cargo.toml" <<TOML
[package]
name = "host-engine"
version = "0.1.0"
edition = "2021"

[dependencies]
slicemap-ao = { path = "$repo", default-features = false }
ash = "0.38"
TOML
cat > "$tmp/host/src/main.rs" <<'RS'
//! Links the engine module and touches its root API, as a host would.
use slicemap_ao::{AoModule, ModuleDesc, Motion};

fn main() {
    // The GLSL a host's own shaders include to query the AO (the script compiles one).
    println!("include: {}", slicemap_ao::GLSL_INCLUDE_DIR);
    let motion = Motion::Static;
    let _ = std::mem::size_of::<AoModule>() + std::mem::size_of::<ModuleDesc>();
    // Creating a context needs a Vulkan driver; building and linking is what this checks.
    match slicemap_ao::Context::new(&slicemap_ao::ContextDesc::default()) {
        Ok(ctx) => println!("host-engine: {:?} on {}", motion, ctx.device_name()),
        Err(e) => println!("host-engine: {:?}, no device here: {e}", motion),
    }
}
RS
cd "$tmp/host"
# The host's own target folder: nothing built for slicemap-ao itself is reused.
export CARGO_TARGET_DIR="$tmp/target"
cargo build --release --quiet
tree="$(cargo tree --prefix none -e normal,build)"
for crate in clap plotters indicatif obvhs rayon tobj gltf image serde_json anyhow shaderc; do
    if grep -q "^$crate v" <<<"$tree"; then
        echo "error: $crate is in a default-features = false host's dependency tree" >&2
        exit 1
    fi
done
out="$("$CARGO_TARGET_DIR/release/host-engine")"
echo "$out"
# A host fragment shader that queries the AO through the include, compiled as a host's build
# script would compile it: from the folder the crate names.
include="$(sed -n 's/^include: //p' <<<"$out")"
cat > "$tmp/query.frag" <<'GLSL'
#version 460
#extension GL_GOOGLE_include_directive : require
#define SLICEMAP_AO_SET 1
#include "slicemap_ao.glsl"
layout(location = 0) in vec3 world_pos;
layout(location = 1) in vec3 world_normal;
layout(location = 0) out vec4 colour;
void main() {
    float ao = slicemap_ao(world_pos, world_normal) * slicemap_ao_point(world_pos);
    colour = vec4(slicemap_bent_normal(world_pos, world_normal) * ao, 1.0);
}
GLSL
glslc --target-env=vulkan1.3 -O -Werror -I "$include" -o "$tmp/query.spv" "$tmp/query.frag"
echo "dependent build: ok ($(grep -c . <<<"$(sort -u <<<"$tree")") crates)"
