"""Where the follower's hand went down, against where the object was: the lateral reach error
of evaluated rollouts (a diagnostic for the reports' "descends and closes, not lifted").

For each rollout, the reach point: the tool point (Pinocchio forward kinematics of the 50 Hz
follower angles) when the gripper closes for the grasp (the start of its longest stretch 0.2
rad below its widest, after opening by 0.2 rad), or at its lowest if it never closes. And the
object's centre where the scene put it: the grid position plus the placement perturbation of
the rollout's seed (``sim.scene.object_xy``, the evaluation's default +-3 mm). The lateral
error is the reach point's y minus the object's y [cm]; the reached position is the reach
point's y in grid units (3 cm per unit), so a hand that goes exactly to the object reaches the
object's position. Rollouts whose tool point never gets below 8 cm above the table (no
descent) have no reach and are only counted.

Per run and position: the mean and spread of the lateral error, and how many lifted. Per run:
the least-squares slope of reached against object position (1 = the hand follows the object,
0 = one motion whatever the image) and the RMS error of the lifted and of the failed rollouts.
Written: STEM.md (tables), STEM.json, STEM.png (reached against object position).

    python tools/research/reach_error.py results/table1_recon/rollouts/ss-w-s0 [...] --out STEM
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run from a checkout

from robot_model.dynamics import ArmDynamics  # noqa: E402
from robot_model.spec import GRIPPER  # noqa: E402
from sim.scene import GRID_CENTER, GRID_SPACING, object_xy  # noqa: E402
from tools.research.failure_classes import GRIPPER_MOVE_RAD, NO_DESCENT_Z_M  # noqa: E402


def closing_step(grip: np.ndarray) -> int | None:
    """The 50 Hz step at which the gripper [rad] closes for the grasp: the start of its longest
    closed stretch, closed meaning it has opened by more than GRIPPER_MOVE_RAD from its start
    and is now that far below the widest it has been (a brief twitch in the air is not the
    grasp; the grasp stays closed until the release). None if it never closes."""
    widest = np.maximum.accumulate(grip)
    closed = (widest - grip[0] > GRIPPER_MOVE_RAD) & (widest - grip > GRIPPER_MOVE_RAD)
    if not closed.any():
        return None
    edges = np.diff(np.r_[0, closed.astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int(starts[np.argmax(ends - starts)])


def tool_points(theta: np.ndarray, dyn: ArmDynamics) -> np.ndarray:
    """The tool point (x, y, z) [m, base frame = world] at each 50 Hz step of angles [rad]."""
    return np.array([np.array(dyn.tcp_pose(q).translation) for q in theta])  # copies: reused


def reach_point(theta: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, bool]:
    """Where the hand tried to grasp: the tool point (of :func:`tool_points`) at
    :func:`closing_step`, else at its lowest; and whether the gripper closed."""
    step = closing_step(theta[:, GRIPPER])
    if step is None:
        return points[int(np.argmin(points[:, 2]))], False
    return points[step], True


def rollout_reach(meta: dict, theta: np.ndarray, dyn: ArmDynamics) -> dict:
    """One rollout's reach: object and reached grid positions, lateral error [cm] and height
    [cm] of the reach point (no reach when the tool point never gets below 8 cm), lifted."""
    points = tool_points(theta, dyn)
    point, closed = reach_point(theta, points)
    _, object_y = object_xy(meta["position"], meta.get("seed"))
    descended = points[:, 2].min() < NO_DESCENT_Z_M
    return {
        "position": float(meta["position"]),
        "reached": float(point[1] / GRID_SPACING + GRID_CENTER) if descended else None,
        "error_cm": float((point[1] - object_y) * 100) if descended else None,
        "height_cm": float(point[2] * 100),
        "closed": closed,
        "lifted": bool(meta["lifted"]),
    }


class RolloutError(ValueError):
    """A rollout file that is not an evaluation rollout (bilateral-eval's .json + .npz)."""


def run_reaches(rollouts: Path, dyn: ArmDynamics) -> list[dict]:
    reaches = []
    for meta_path in sorted(rollouts.glob("*.json")):
        meta = json.loads(meta_path.read_text())
        arrays = meta_path.with_suffix(".npz")
        if not isinstance(meta, dict) or not {"position", "lifted"} <= meta.keys():
            raise RolloutError(f"{meta_path}: not a rollout record (needs position and lifted)")
        if not arrays.exists():
            raise RolloutError(f"{meta_path}: its rollout arrays {arrays.name} are missing")
        theta = np.load(arrays)["features"][:, :8]
        reaches.append(rollout_reach(meta, theta, dyn))
    return reaches


def summarise(reaches: list[dict]) -> dict:
    """Per position (mean/sd error, lifted, no descent) and the run's slope and RMS errors."""
    per_position = {}
    for p in sorted({r["position"] for r in reaches}):
        here = [r for r in reaches if r["position"] == p]
        errors = [r["error_cm"] for r in here if r["error_cm"] is not None]
        per_position[f"{p:+.1f}"] = {
            "rollouts": len(here),
            "lifted": sum(r["lifted"] for r in here),
            "no_descent": len(here) - len(errors),
            "error_cm_mean": float(np.mean(errors)) if errors else None,
            "error_cm_sd": float(np.std(errors)) if errors else None,
            "height_cm_mean": float(np.mean([r["height_cm"] for r in here])),
        }
    down = [r for r in reaches if r["reached"] is not None]
    slope = None
    if len({r["position"] for r in down}) >= 2:
        slope = float(np.polyfit([r["position"] for r in down], [r["reached"] for r in down], 1)[0])

    def rms(rows):
        return float(np.sqrt(np.mean([r["error_cm"] ** 2 for r in rows]))) if rows else None

    return {
        "slope": slope,
        "rms_error_cm_lifted": rms([r for r in down if r["lifted"]]),
        "rms_error_cm_failed": rms([r for r in down if not r["lifted"]]),
        "per_position": per_position,
    }


def markdown(summaries: dict[str, dict]) -> str:
    positions = sorted({p for s in summaries.values() for p in s["per_position"]}, key=float)
    lines = [
        "# Lateral reach error [cm]: where the hand closes minus the object's centre, in y",
        "",
        "Mean over the rollouts that descend (sd in brackets); `lifted` out of the rollouts.",
        "",
        "| run | slope | RMS lifted | RMS failed | " + " | ".join(positions) + " |",
        "|---|---|---|---|" + "---|" * len(positions),
    ]

    def number(value, digits=1):
        return "-" if value is None else f"{value:.{digits}f}"

    for name, s in summaries.items():
        cells = []
        for p in positions:
            c = s["per_position"].get(p)
            if c is None:
                cells.append("")
                continue
            error = number(c["error_cm_mean"])
            if c["error_cm_sd"] is not None:
                error += f" ({c['error_cm_sd']:.1f})"
            cells.append(f"{error}, {c['lifted']}/{c['rollouts']}")
        lines.append(
            f"| {name} | {number(s['slope'], 2)} | {number(s['rms_error_cm_lifted'])} | "
            f"{number(s['rms_error_cm_failed'])} | " + " | ".join(cells) + " |"
        )
    lines += [
        "",
        "`slope`: least-squares slope of the reached grid position against the object's (1 = "
        "the hand follows the object, 0 = one motion). The object is 4 cm wide, a grid unit 3 cm.",
    ]
    return "\n".join(lines) + "\n"


def figure(reaches: dict[str, list[dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(reaches)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2), squeeze=False, sharey=True)
    for ax, (name, rows) in zip(axes[0], reaches.items(), strict=True):
        lo, hi = -1.0, 5.0
        ax.plot([lo, hi], [lo, hi], color="0.6", lw=1, label="at the object")
        for lifted, style in (
            (True, dict(c="tab:green", marker="o")),
            (False, dict(c="tab:red", marker="x")),
        ):
            pts = [
                (r["position"], r["reached"])
                for r in rows
                if r["lifted"] == lifted and r["reached"] is not None
            ]
            if pts:
                x, y = np.array(pts).T
                jitter = np.linspace(-0.12, 0.12, len(x)) if len(x) > 1 else 0.0
                ax.scatter(x + jitter, y, s=14, label="lifted" if lifted else "failed", **style)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("object position [grid unit]")
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("reached position [grid unit]")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rollouts", type=Path, nargs="+", help="rollout directories of runs")
    parser.add_argument("--out", type=Path, required=True, help="output stem: STEM.md/.json/.png")
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")
    args = parser.parse_args(argv)
    outputs = [args.out.with_suffix(s) for s in (".md", ".json", ".png")]
    if not args.force and any(p.exists() for p in outputs):
        existing = ", ".join(str(p) for p in outputs if p.exists())
        parser.exit(2, f"reach_error: error: {existing} exists; pass --force to overwrite\n")
    names = [d.name for d in args.rollouts]
    reaches = {}
    dyn = ArmDynamics()
    for d in args.rollouts:
        if not list(d.glob("*.json")):
            parser.exit(2, f"reach_error: error: {d}: no rollout *.json files\n")
        key = d.name if names.count(d.name) == 1 else str(d)
        try:
            reaches[key] = run_reaches(d, dyn)
        except RolloutError as exc:
            parser.exit(2, f"reach_error: error: {exc}\n")
    summaries = {name: summarise(rows) for name, rows in reaches.items()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    text = markdown(summaries)
    outputs[0].write_text(text)
    outputs[1].write_text(json.dumps({"summary": summaries, "rollouts": reaches}, indent=1) + "\n")
    figure(reaches, outputs[2])
    print(text, end="")
    print("wrote " + ", ".join(str(p) for p in outputs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
