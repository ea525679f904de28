#!/usr/bin/env bash
# Create or reuse .venv and install the project, plus the EGL/Mesa libraries that headless MuJoCo
# rendering needs (apt-get when root; otherwise a message naming the packages).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}

need_pkgs=()
# The linker cache, read once and matched without a pipe: `ldconfig -p | grep -q` under
# pipefail reports a library missing when grep's early exit kills ldconfig with SIGPIPE.
ld_cache=$(ldconfig -p 2>/dev/null || true)
have_lib() { [[ "$ld_cache" == *"$1"* ]]; }
have_lib 'libEGL.so.1' || need_pkgs+=(libegl1)
have_lib 'libGL.so.1' || need_pkgs+=(libgl1)
have_lib 'libgbm.so.1' || need_pkgs+=(libgbm1)
# Mesa's software rasteriser: any one of its driver files will do (names differ by release).
have_dri() {
    local f
    for f in /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/llvmpipe_dri.so /usr/lib/*/dri/libdril_dri.so; do
        [ -e "$f" ] && return 0
    done
    return 1
}
have_dri || need_pkgs+=(libgl1-mesa-dri)
have_lib 'libEGL_mesa.so.0' || need_pkgs+=(libegl-mesa0)
if [ ${#need_pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "installing headless rendering libraries: ${need_pkgs[*]}"
        DEBIAN_FRONTEND=noninteractive apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
    else
        echo "missing system libraries for headless rendering: ${need_pkgs[*]}" >&2
        echo "install them with: sudo apt-get install ${need_pkgs[*]}" >&2
        exit 1
    fi
fi

stamp="$VENV/.installed"
if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
fi
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ constraints.txt -nt "$stamp" ]; then
    "$VENV/bin/python" -m pip install -q --upgrade pip
    # torch first, pinned, so that no other requirement can pull a multi-GB CUDA build.
    "$VENV/bin/python" -m pip install -q "torch==2.13.0"
    # constraints.txt pins the releases that set the results (physics, dynamics, numerics).
    "$VENV/bin/python" -m pip install -q -c constraints.txt -e ".[dev]"
    touch "$stamp"
fi
