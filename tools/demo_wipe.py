"""``make demo-wipe``: the force task end to end, into a new ``runs/demo-wipe-<UTC time>/``.

The operator wipes a pad of unknown height through the leader (55 demonstrations at the 11
heights -0.5..4.5 cm), the chunked policy is trained twice on them, commanding force (``bilateral``:
the follower under the 4-channel law) and positions only (``position``: the follower under
position control), and both wipe the 11 evaluation heights -0.5..4.5 cm. The two rows are
printed side by side with the spread of the three training seeds measured beforehand
(results/wipe_contact). ``--quick`` shrinks every stage to a smoke run of a few minutes.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The policies' signals (learning.chunked.SIGNALS), one configuration each; the sizes are
#: the ``wipe`` preset's (the recipe of results/wipe_contact).
CONFIGS = ROOT / "results" / "wipe" / "configs"
#: The recipe's three training seeds, measured (the rows the demo prints beside its own):
#: best.pt at ACT's m = 0.01 (round 3, reading A), and the recipe, the closed-loop choice at
#: m = 0.1 (round 6, reading C). The demo itself evaluates best.pt at m = 0.1, the closed-loop
#: choice's validation rollouts left out for time.
MEASURED = {
    "best.pt, m 0.01": ROOT / "results" / "wipe_contact" / "eval3",
    "the recipe": ROOT / "results" / "wipe_contact" / "eval6",
}


@dataclass(frozen=True)
class WipeDemo:
    """The stages' sizes (the recipe of results/wipe_contact by default)."""

    heights_cm: tuple[float, ...] = (-0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
    per_height: int = 5
    val_per_height: int = 1
    #: The operator's end (bilateral.tasks.wipe.operator.WipeTiming): the recipe's is back at
    #: its start, resting 0.4 s (parking above it failed: results/wipe_contact, round 4).
    park_rise_m: float = 0.0
    rest_s: float = 0.4
    preset: str = "wipe"
    epochs: int | None = None  # the preset's
    trials: int = 2
    eval_heights_cm: tuple[float, ...] | None = None  # the 11 evaluation heights
    horizon_scale: float = 1.5
    policies: tuple[str, ...] = ("bilateral", "position")


QUICK = WipeDemo(
    heights_cm=(0.0, 4.0),
    per_height=2,
    preset="smoke",
    trials=1,
    eval_heights_cm=(0.0, 4.0),
    horizon_scale=1.0,
)


def _measured(signals: str) -> str:
    """'best.pt a / b / c %; ...' over the recipe's measured seeds, or 'not measured'."""
    parts = []
    for reading, folder in MEASURED.items():
        rates = []
        for seed in range(3):
            path = folder / f"{signals}-s{seed}" / "success.json"
            if path.exists():
                rates.append(100 * json.loads(path.read_text())["success_rate"])
        if rates:
            parts.append(f"{reading} " + " / ".join(f"{r:.1f}" for r in rates) + " %")
    return "; ".join(parts) if parts else "not measured"


def run(out: Path, demo: WipeDemo, progress: bool = True) -> str:
    """Collect, train, evaluate; returns the side-by-side table (also ``out/report.md``)."""
    from bilateral.tasks.wipe.collect import collect_wipe
    from bilateral.tasks.wipe.operator import WipeTiming
    from learning.evaluate import main as evaluate
    from learning.train import main as train

    started = time.monotonic()
    stamp = []

    def stage(name: str) -> None:
        stamp.append(f"- {name}: {(time.monotonic() - started) / 60:.1f} min")
        print(f"[{(time.monotonic() - started) / 60:5.1f} min] {name}", flush=True)

    data = out / "data"
    heights = tuple(h / 100.0 for h in demo.heights_cm)
    timing = WipeTiming(rest_s=demo.rest_s, park_rise_m=demo.park_rise_m)
    summary = collect_wipe(data, heights, demo.per_height, demo.val_per_height, 0, progress,
                           timing=timing)  # fmt: skip
    done = sum(c["success"] for c in summary["by_height"].values())
    stage(f"collected {len(heights) * demo.per_height} demonstrations ({done} succeeded)")
    rows = []
    for signals in demo.policies:
        run_dir = out / signals
        argv = ["--family", "chunked", "--encoder", "mlp", "--preset", demo.preset]
        argv += ["--config", str(CONFIGS / f"{signals}.toml"), "--data", str(data)]
        argv += ["--out", str(run_dir), "--seed", "0"]
        if demo.epochs is not None:
            argv += ["--epochs", str(demo.epochs)]
        if not progress:
            argv.append("--no-progress")
        if train(argv) != 0:
            raise RuntimeError(f"training the {signals} policy failed (see above)")
        stage(f"trained {signals}")
        evaluation = out / "eval" / signals
        argv = ["--task", "wipe", "--policy", str(run_dir / "best.pt"), "--out", str(evaluation)]
        argv += ["--trials", str(demo.trials), "--horizon-scale", str(demo.horizon_scale)]
        argv += ["--workers", "2"]
        if demo.eval_heights_cm is not None:
            argv += ["--heights", *map(str, demo.eval_heights_cm)]
        if not progress:
            argv.append("--no-progress")
        code = evaluate(argv)
        if code != 0:
            raise RuntimeError(f"evaluating the {signals} policy failed (see above)")
        stage(f"evaluated {signals}")
        rows.append((signals, json.loads((evaluation / "success.json").read_text())))
    table = _table(rows, demo)
    report = out / "report.md"
    report.write_text(
        "# The force task, end to end\n\n" + table + "\n## Time\n\n" + "\n".join(stamp) + "\n"
    )
    return table


def _table(rows, demo: WipeDemo) -> str:
    first = rows[0][1]["by_height"]
    heads = list(first)
    lines = [
        f"Success [%] per pad height [cm], {demo.trials} trials each, the rollout "
        f"{demo.horizon_scale} x the padded demonstration length:",
        "",
        "| policy | " + " | ".join(heads) + " | mean | the recipe's 3 seeds, 11 x 5 (measured) |",
        "|---" * (len(heads) + 3) + "|",
    ]
    for signals, s in rows:
        cells = [
            100 * s["by_height"][h]["success"] / max(1, s["by_height"][h]["trials"]) for h in heads
        ]
        lines.append(
            f"| {signals} | "
            + " | ".join(f"{c:.0f}" for c in cells)
            + f" | {100 * s['success_rate']:.1f} | {_measured(signals)} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("runs"),
        help="parent directory; each demo gets OUT/demo-wipe-<UTC time>/",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="4 demonstrations, smoke-sized policies, 1 trial per height",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    args = parser.parse_args(argv)
    out = args.out / time.strftime("demo-wipe-%Y%m%d-%H%M%S", time.gmtime())
    print(f"run directory: {out}")
    table = run(out, QUICK if args.quick else WipeDemo(), progress=not args.no_progress)
    print("\n" + table)
    print(f"report: {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
