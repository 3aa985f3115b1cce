#!/usr/bin/env bash
# Installs what slicemap-ao builds and tests against on Debian 12: lavapipe (Mesa's CPU Vulkan
# driver), the Vulkan loader, the Khronos validation layer, glslc (shaderc's GLSL compiler,
# which build.rs runs), and DejaVu Sans for the report's plot (read at run time).
set -euo pipefail
packages=(mesa-vulkan-drivers libvulkan1 vulkan-validationlayers glslc fonts-dejavu-core)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -q
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
fi
