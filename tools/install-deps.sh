#!/usr/bin/env bash
# Installs the system packages the workspace builds against, if they are missing:
# OpenCV 4 with its contrib modules (ArUco), clang (the opencv crate's binding generator) and
# the DejaVu font (the text of glide-report's figures).
# Called by services/start.sh and tests/run.sh; safe to run again.
set -euo pipefail

rustup_hint="install a Rust toolchain with rustup (https://rustup.rs), then open a new shell"
command -v cargo >/dev/null || { echo "install-deps: cargo not found; $rustup_hint" >&2; exit 1; }
command -v rustc >/dev/null || { echo "install-deps: rustc not found; $rustup_hint" >&2; exit 1; }

packages=(libopencv-dev clang pkg-config make python3-venv fonts-dejavu-core)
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

command -v python3 >/dev/null || {
    echo "install-deps: python3 not found (the Python test peers need it); install it with 'apt-get install python3 python3-venv'" >&2
    exit 1
}

# Python peers of two tests, pinned to the versions the tests were written against, in
# target/py-venv: ur-rtde for the simulator's interoperability test
# (tools/sim/ur-controller/tests/python_ur_rtde.rs; its wheel bundles what it links), and the mcap reader
# that checks a recording opens outside our code (tests/e2e/record_replay.rs).
python_packages=("ur-rtde==1.6.5" "mcap==1.6.0")
py_venv="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/target/py-venv"
check='import importlib.metadata as m, sys
for spec in sys.argv[1:]:
    name, version = spec.split("==")
    if m.version(name) != version: sys.exit(1)'
if ! "$py_venv/bin/python" -c "$check" "${python_packages[@]}" 2>/dev/null; then
    echo "install-deps: creating $py_venv with ${python_packages[*]}"
    rm -rf "$py_venv"
    python3 -m venv "$py_venv" || {
        echo "install-deps: 'python3 -m venv' failed; install the venv module with 'apt-get install python3-venv'" >&2
        exit 1
    }
    "$py_venv/bin/pip" install -q --disable-pip-version-check "${python_packages[@]}" || {
        echo "install-deps: pip could not install ${python_packages[*]}: they come from the Python package index, so this step needs the network" >&2
        rm -rf "$py_venv"
        exit 1
    }
fi
