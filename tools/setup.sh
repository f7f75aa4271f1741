#!/usr/bin/env bash
# Installs the Debian 12 packages rtvg needs to build, render and test.
# Idempotent: packages already present are skipped, and `apt-get update`
# runs only when something is missing.
set -euo pipefail

PKGS=(
  mesa-vulkan-drivers      # lavapipe, the CPU Vulkan driver
  libvulkan1               # the Vulkan loader
  libvulkan-dev
  vulkan-validationlayers  # VK_LAYER_KHRONOS_validation
  vulkan-tools             # vulkaninfo (diagnostics only)
  libshaderc-dev           # glslang/shaderc static libraries linked by build.rs
  glslang-dev
  spirv-tools
  pkg-config
  build-essential
)

missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "rtvg setup: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update
  $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
else
  echo "rtvg setup: system packages present"
fi

if ! command -v cargo >/dev/null 2>&1; then
  if [ -x "$HOME/.cargo/bin/cargo" ]; then
    export PATH="$HOME/.cargo/bin:$PATH"
  else
    echo "rtvg setup: cargo not found; install Rust (https://rustup.rs) and rerun" >&2
    exit 1
  fi
fi
