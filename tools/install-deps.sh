#!/usr/bin/env bash
# Installs the system packages the workspace builds against, if they are missing:
# OpenCV 4 with its contrib modules (ArUco) and clang (the opencv crate's binding generator).
# Called by services/start.sh and tests/run.sh; safe to run again.
set -euo pipefail

packages=(libopencv-dev clang pkg-config)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if ((${#missing[@]})); then
    echo "install-deps: installing system packages with apt: ${missing[*]}"
    sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null || { echo "install-deps: need root or sudo to install ${missing[*]}" >&2; exit 1; }
        sudo="sudo"
    fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

command -v cargo >/dev/null || { echo "install-deps: cargo not found; install a Rust toolchain (rustup) first" >&2; exit 1; }
