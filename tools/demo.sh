#!/usr/bin/env bash
# Installs the system packages (Debian 12, as root), builds rtvg and renders
# the built-in default scene to rtvg-default.png, printing its timing.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup.sh
export PATH="$HOME/.cargo/bin:$PATH"
cargo build --release --locked
./target/release/rtvg render -o rtvg-default.png "$@"
