#!/usr/bin/env bash
# Builds, in a temporary folder, a crate that depends on slicemap-ao by path with
# default-features = false, as a host engine would: no .cargo/config.toml of ours, only the
# packages scripts/setup.sh installs. Fails when it does not build, or when a tooling crate
# (CLI, plots, progress bars, BVH, thread pool, OBJ, glTF, PNG) reaches the host's dependency tree.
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
"$CARGO_TARGET_DIR/release/host-engine"
echo "dependent build: ok ($(grep -c . <<<"$(sort -u <<<"$tree")") crates)"
