"""The installable package: a wheel built from this tree carries every package and the link's
DBC files (a non-editable install reads them from the wheel, bilateral.codec.DBC_DIR)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bilateral", "controllers", "learning", "robot_model", "sim")


def test_wheel_holds_every_package_and_the_dbc_files(tmp_path):
    # Built from a copy: setuptools writes build/ and *.egg-info into the tree it builds.
    source = tmp_path / "source"
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package, source / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    build = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(wheels),
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stderr
    # setuptools warns when a folder with package data is not a listed package: it may stop
    # shipping such data.
    assert "absent from the `packages` configuration" not in build.stderr
    (wheel,) = wheels.glob("crane_x7_bilateral-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        for dbc in sorted((ROOT / "bilateral" / "dbc").glob("*.dbc")):
            inside = f"bilateral/dbc/{dbc.name}"
            assert inside in names
            assert archive.read(inside) == dbc.read_bytes()
        for package in PACKAGES:
            for module in (ROOT / package).glob("*.py"):
                assert f"{package}/{module.name}" in names
