"""``python -m robot_model export DIR``: write the generated MJCF and URDF of the CRANE-X7."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from robot_model import mjcf, urdf


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m robot_model", description="CRANE-X7 model tools."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    export = sub.add_parser("export", help="write DIR/crane_x7.xml (MJCF) and DIR/crane_x7.urdf")
    export.add_argument("dir", type=Path, help="output directory (created if missing)")
    export.add_argument("--force", action="store_true", help="overwrite existing files")
    args = parser.parse_args(argv)

    out: Path = args.dir
    targets = {
        out / "crane_x7.xml": mjcf.standalone_mjcf(),
        out / "crane_x7.urdf": urdf.urdf_string(),
    }
    existing = [str(p) for p in targets if p.exists()]
    if existing and not args.force:
        print(
            f"error: {', '.join(existing)} already exist; pass --force to overwrite",
            file=sys.stderr,
        )
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"error: cannot create {out}: {exc}", file=sys.stderr)
        return 2
    for path, text in targets.items():
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)
        print(f"wrote {path}")
    print("note: URDF has no armature field; add robot_model.spec.ARMATURE for the servo inertia")
    return 0


if __name__ == "__main__":
    sys.exit(main())
