#!/usr/bin/env bash
# The AO pass against GTAO 3x3 and SSAO 16 on the same machine at the same moment: for each
# scene, ROUNDS rounds of `render --json` alternating the configurations, and the median over
# rounds of each configuration's AO(+upsample) ms over GTAO's ms of the same round.
#
#   scripts/compare-ao.sh [--size WxH] [--rounds N] [--k K] SCENE... [-- EXTRA RENDER ARGS]
#
# Configurations: volumetric at full resolution, volumetric at --ao-scale 0.5, GTAO 3x3 and
# SSAO 16; also prints the mean slicemap loads per shaded pixel. Needs a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
size=512x512; rounds=5; k=4; scenes=(); extra=()
while [ $# -gt 0 ]; do
    case "$1" in
        --size) size="$2"; shift 2 ;;
        --rounds) rounds="$2"; shift 2 ;;
        --k) k="$2"; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        *) scenes+=("$1"); shift ;;
    esac
done
[ ${#scenes[@]} -gt 0 ] || scenes=(builtin:default builtin:room builtin:many)
bin=target/release/slicemap-ao
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
ms() { # render args... -> "ao upsample loads"
    "$bin" render --json --frames 7 --size "$size" --out "$out/x.png" "$@" |
        python3 -c 'import json,sys; j=json.load(sys.stdin); p=j["passes"]; print(p["ao"], p.get("upsample",0), j.get("ao_loads_per_pixel",0))'
}
for scene in "${scenes[@]}"; do
    loads=$(ms --scene "$scene" --voxels-per-radius "$k" --count-loads "${extra[@]}" | cut -d' ' -f3)
    for r in $(seq "$rounds"); do
        read -r vol _ _ <<<"$(ms --scene "$scene" --voxels-per-radius "$k" "${extra[@]}")"
        read -r half up _ <<<"$(ms --scene "$scene" --voxels-per-radius "$k" --ao-scale 0.5 "${extra[@]}")"
        read -r gtao _ _ <<<"$(ms --scene "$scene" --method gtao)"
        read -r ssao _ _ <<<"$(ms --scene "$scene" --method ssao)"
        echo "$scene $vol $half $up $gtao $ssao"
    done | LOADS="$loads" SCENE="$scene" K="$k" SIZE="$size" python3 -c '
import os, sys, statistics as st
rows = [list(map(float, l.split()[1:])) for l in sys.stdin]
vol = st.median(r[0] / r[3] for r in rows)
half = st.median((r[1] + r[2]) / r[3] for r in rows)
ssao = st.median(r[4] / r[3] for r in rows)
med = lambda i: st.median(r[i] for r in rows)
e = os.environ
scene, k, size, loads = e["SCENE"], e["K"], e["SIZE"], float(e["LOADS"])
print(f"{scene} K={k} {size}: AO {med(0):.2f} ms = {vol:.2f}x GTAO 3x3 ({med(3):.2f} ms); "
      f"half-res AO + upsample {med(1):.2f} + {med(2):.2f} ms = {half:.2f}x; SSAO 16 {ssao:.2f}x; "
      f"loads {loads:.2f} per shaded pixel")'
done
