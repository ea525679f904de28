#!/usr/bin/env bash
# Load a bilateral-export LeRobot dataset with lerobot's own LeRobotDataset and compare it with
# the HDF5 source (tests/test_export.py, test_loads_in_lerobot included).
#
# lerobot 0.4.4 requires torch < 2.11 and its torchvision import does not load beside the
# project's CPU torch 2.13, so it lives in its own environment, .venv-lerobot, with the torch
# that lerobot asks for (a few GB, CUDA libraries included; it runs on the CPU). The project's
# other dependencies are installed there too, without its torch pin.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${LEROBOT_VENV:-.venv-lerobot}  # another place: LEROBOT_VENV=DIR
PY=${PYTHON:-$(command -v python3.11 || command -v python3)}
if [ ! -x "$VENV/bin/python" ]; then
    "$PY" -m venv "$VENV"
fi
if [ ! -f "$VENV/.installed" ] || [ pyproject.toml -nt "$VENV/.installed" ]; then
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q "lerobot==0.4.4"
    deps=$("$VENV/bin/python" - <<'PY'
import tomllib
p = tomllib.load(open("pyproject.toml", "rb"))["project"]
deps = [d for d in p["dependencies"] if not d.replace(" ", "").startswith("torch")]
deps += [d for d in p["optional-dependencies"]["dev"] if not d.startswith(p["name"])]
print("\n".join(deps))
PY
)
    mapfile -t deps <<<"$deps"
    "$VENV/bin/python" -m pip install -q "${deps[@]}"
    "$VENV/bin/python" -m pip install -q --no-deps -e .
    touch "$VENV/.installed"
fi
export MUJOCO_GL=${MUJOCO_GL:-egl}
# -rs lists skips; a skipped lerobot test here is a failure of this check.
out=$("$VENV/bin/python" -m pytest -q -rs -p no:cacheprovider tests/test_export.py "$@" 2>&1) || {
    echo "$out"; exit 1; }
echo "$out"
if grep -q "SKIPPED" <<<"$out"; then
    echo "check_lerobot_export: a test was skipped: lerobot did not import in $VENV" >&2
    exit 1
fi
