"""tools/setup_env.sh (make setup, run by make test and make demo): its library check cannot
report an installed library missing, and it never calls apt-get when nothing is missing."""

import glob
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBS = ("libEGL.so.1", "libGL.so.1", "libgbm.so.1", "libEGL_mesa.so.0")


def _stub(directory: Path, name: str, body: str) -> None:
    path = directory / name
    path.write_text("#!/usr/bin/env bash\n" + body)
    path.chmod(0o755)


@pytest.mark.skipif(
    not glob.glob("/usr/lib/*/dri/*_dri.so") or not (ROOT / ".venv" / ".installed").exists(),
    reason="needs an installed environment (make setup) with Mesa's driver files",
)
def test_a_long_linker_cache_finds_its_libraries_and_apt_get_is_not_called(tmp_path):
    # The libraries first, then 2 MB more: a reader that stops at the first match leaves
    # this ldconfig writing into a closed pipe (SIGPIPE), which pipefail reported as missing.
    lines = "".join(f'echo "\\t{lib} (libc6,x86-64) => /usr/lib/{lib}"\n' for lib in LIBS)
    _stub(tmp_path, "ldconfig", lines + "yes 'filler line of the cache' | head -c 2000000\n")
    marker = tmp_path / "apt-get-called"
    _stub(tmp_path, "apt-get", f'touch "{marker}"; exit 1\n')
    env = {**os.environ, "PATH": f"{tmp_path}:{os.environ['PATH']}"}
    done = subprocess.run(
        ["bash", "tools/setup_env.sh"], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert not marker.exists() and "missing" not in done.stderr


def test_a_missing_library_is_named(tmp_path):
    _stub(tmp_path, "ldconfig", "echo nothing here\n")
    _stub(tmp_path, "apt-get", "exit 1\n")
    _stub(tmp_path, "id", "echo 1000\n")  # not root: the script names what to install
    env = {**os.environ, "PATH": f"{tmp_path}:{os.environ['PATH']}"}
    done = subprocess.run(
        ["bash", "tools/setup_env.sh"], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 1
    assert "missing system libraries for headless rendering: libegl1 libgl1 libgbm1" in done.stderr
