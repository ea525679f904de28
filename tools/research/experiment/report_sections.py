"""The sections of the report: Table I beside the paper, the open questions, validation
selection, ensembles and the diagnostics of what fails."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tools.research.experiment.configs import expected_config
from tools.research.experiment.protocol import Protocol
from tools.research.experiment.runs import run_history
from tools.research.experiment.studies import (
    ENCODER_LABEL,
    PAPER_POSITIONS,
    PAPER_TABLE,
    STUDIES,
    Variant,
)


def ensemble_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    """The ensembles' rows beside their members' (OUT/ensembles/success.json)."""
    path = out / "ensembles" / "success.json"
    if not path.exists():
        return []
    report = json.loads(path.read_text())
    cols = " | ".join(f"{p:g}" for p in positions)
    lines = [
        "## Ensembles of the training seeds (a separate recipe)",
        "",
        "Each model's finished seeds acting as one policy: at every 50 Hz step each member "
        "gets the same joints and frame and keeps its own LSTM state, and the command is the "
        "uniform mean of their predictions (`learning/ensemble.py`; the files are in "
        "`ensembles/`). Same positions, trials and perturbations as the table above, so each "
        "trial is paired with the members' own. K trainings and K networks at run time: not a "
        "cell of the paper's Table I, which is one network per cell.",
        "",
        f"| model | members | {cols} | total | lowest position | members alone (mean) | "
        "goal (>= 90 %, every position >= 60 %) |",
        "|" + "---|" * (len(positions) + 6),
    ]
    from learning.ensemble import ensemble_members

    for file, model in report["models"].items():
        members = [m.parent.name for m in ensemble_members(path.parent / Path(file).name)]
        rates = position_rates(model, positions)
        alone = [100 * by_run[m]["total"] for m in members if m in by_run]
        spread = (
            f"{min(alone):.1f}-{max(alone):.1f} ({np.mean(alone):.1f})"
            if alone
            else "not evaluated"
        )
        met = 100 * model["total"] >= 90.0 and min(rates) >= 60.0
        lines.append(
            f"| {Path(file).stem} | {', '.join(members)} | "
            + " | ".join(f"{v:.0f}" for v in rates)
            + f" | **{100 * model['total']:.1f}** | {min(rates):.0f} | {spread} | "
            + ("met" if met else "missed")
            + " |"
        )
    return lines + ["", "![ensembles per position](ensembles/success.png)", ""]


def selection_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    """The seed each model's closed-loop validation chose, and its row of the table."""
    found = sorted((out / "selection").glob("*/selection.json"))
    if not found:
        return []
    lines = [
        "## The seed chosen by closed-loop validation",
        "",
        f"Each model's seeds rolled out at the training positions "
        f"{', '.join(f'{p:g}' for p in proto.positions)} x {proto.validation_trials} trials "
        f"with perturbation seed {proto.validation_seed} (never the evaluation's "
        f"{proto.eval_seed}); the rule: most lifted, then most placed, then the lower seed "
        "(`bilateral-select`, `selection/<model>/`). Positions between the training positions "
        "are unseen by the choice.",
        "",
        "| model | validation lifted per seed | chosen | its success | its lowest position | "
        "mean over seeds |",
        "|---|---|---|---|---|---|",
    ]
    for path in found:
        sel = json.loads(path.read_text())
        ranked = sorted(sel["ranking"], key=lambda r: r["seed"])
        per_seed = ", ".join(f"s{r['seed']} {r['lifted']}/{r['rollouts']}" for r in ranked)
        chosen = by_run.get(sel["selected_run"])
        totals = [100 * by_run[r["run"]]["total"] for r in ranked if r["run"] in by_run]
        if chosen is None:
            cells = "not evaluated | - "
        else:
            lowest = min(position_rates(chosen, positions))
            cells = f"{100 * chosen['total']:.1f} % | {lowest:.0f} % "
        mean = f"{np.mean(totals):.1f} %" if totals else "-"
        chosen_run = sel["selected_run"]
        lines.append(f"| {path.parent.name} | {per_seed} | {chosen_run} | {cells}| {mean} |")
    return lines + [""]


def position_rates(model: dict, positions: list) -> list[float]:
    return [100 * model["positions"][f"{p:g}"]["success_rate"] for p in positions]


def table1_section(proto: Protocol, positions: list, by_run: dict) -> list[str]:
    head = "| model | each layer input | source | " + " | ".join(f"{p:g}" for p in positions)
    lines = [
        "## Success rate [%]",
        "",
        head + " | total |",
        "|" + "---|" * (len(positions) + 4),
    ]
    totals = {}
    grid = [float(p) for p in PAPER_POSITIONS]
    for variant in proto.variants():
        encoder, each = variant.encoder, variant.each
        label = (ENCODER_LABEL[encoder], "w/" if each else "w/o")
        paper = PAPER_TABLE[(encoder, each)]
        lines.append(
            f"| {label[0]} | {label[1]} | paper | "
            + " | ".join(f"{paper[grid.index(p)]:g}" if p in grid else "-" for p in positions)
            + f" | {paper[-1]:.1f} |"
        )
        rates = []
        for seed in proto.seeds:
            model = by_run.get(proto.run_name(variant, seed))
            if model is None:
                lines.append(f"| {label[0]} | {label[1]} | ours, seed {seed} | not run |")
                continue
            row = position_rates(model, positions)
            rates.append(row + [100 * model["total"]])
            lines.append(
                f"| {label[0]} | {label[1]} | ours, seed {seed} | "
                + " | ".join(f"{v:.0f}" for v in row)
                + f" | {100 * model['total']:.1f} |"
            )
        if len(rates) > 1:
            mean = np.mean(rates, axis=0)
            lines.append(
                f"| {label[0]} | {label[1]} | **ours, mean of {len(rates)} seeds** | "
                + " | ".join(f"{v:.0f}" for v in mean[:-1])
                + f" | **{mean[-1]:.1f}** |"
            )
        if rates:
            totals[variant.label] = [r[-1] for r in rates]
    lines += ["", spread_line(totals), ""]
    return lines


def spread_line(totals: dict[str, list[float]]) -> str:
    return "Spread over training seeds (total success, %): " + "; ".join(
        f"{label}: "
        + ", ".join(f"{v:.1f}" for v in vals)
        + (f" (range {max(vals) - min(vals):.1f})" if len(vals) > 1 else " (one seed)")
        for label, vals in totals.items()
    )


#: The open questions' tables: title and the variants in each (the baselines first).
QUESTIONS = (
    (
        "layers",
        "Which layers need the image?",
        ("mlp-wo", "mlp-output", "mlp-first-output", "mlp-first-half", "mlp-second-half", "mlp-w"),
    ),
    (
        "clip",
        "Does random temporal clipping help?",
        ("mlp-wo", "mlp-wo-clip", "mlp-w", "mlp-w-clip"),
    ),
    (
        "shift",
        "Does image-shift augmentation help?",
        ("mlp-wo", "mlp-wo-shift", "mlp-w", "mlp-w-shift"),
    ),
    (
        "noise",
        "Does the input noise matter (raw units vs after normalisation; its size)?",
        ("mlp-wo", "mlp-w", "mlp-w-noise-norm", "mlp-w-noise-x2", "mlp-w-noise-x3"),
    ),
    (
        "first-frame",
        "Does the policy need the live image, or only where the object is (the first frame)?",
        ("mlp-wo", "mlp-wo-first-frame", "mlp-w", "mlp-w-first-frame"),
    ),
    (
        "future",
        "Does a target 0.2-2 s ahead (beside the next step) make the policy read the object?",
        (
            "mlp-wo",
            "mlp-w",
            "mlp-w-future",
            "mlp-second-half",
            "mlp-second-half-future",
            "ss-wo",
            "ss-w",
            "ss-w-future",
        ),
    ),
    (
        "combined",
        "Do the levers add up? (judged at a fresh evaluation seed: results/combined)",
        (
            "mlp-w",
            "mlp-w-noise-x2",
            "mlp-w-future",
            "mlp-w-noise-x2-future",
            "mlp-second-half",
            "mlp-second-half-noise-x2",
        ),
    ),
    (
        "ss-layers",
        "Does the second-half mask carry over to CNN+spatial softmax?",
        ("ss-wo", "ss-w", "ss-second-half"),
    ),
    (
        "length",
        "Does CNN+spatial softmax need the CNN+MLP's 300 epochs (not its 55-minute budget)?",
        ("ss-wo", "ss-w", "ss-wo-300", "ss-w-300"),
    ),
)


def shown_questions(selected: set[str]) -> list[tuple[str, tuple[str, ...]]]:
    """The questions (title, models) a report of the ``selected`` models shows: those whose
    models are all selected (results/combined selects one question's six); when there is none,
    every question with a selected model, with those models only."""
    whole = [(title, names) for _, title, names in QUESTIONS if set(names) <= selected]
    if whole:
        return whole
    parts = [(title, tuple(n for n in names if n in selected)) for _, title, names in QUESTIONS]
    return [(title, names) for title, names in parts if names]


def questions_section(out: Path, proto: Protocol, positions: list, by_run: dict) -> list[str]:
    variants = {v.name: v for v in STUDIES[proto.study]}
    lines = []
    for title, names in shown_questions({v.name for v in proto.variants()}):
        lines += [
            f"## {title}",
            "",
            "| model | image input mask (LSTM layers, output) | seed | "
            + " | ".join(f"{p:g}" for p in positions)
            + " | total |",
            "|" + "---|" * (len(positions) + 4),
        ]
        totals = {}
        for name in names:
            variant = variants[name]
            mask = variant_mask(out, proto, variant)
            extra = ", ".join(f"{k} {v}" for k, v in variant.train)
            label = variant.label + (f" ({extra})" if extra else "")
            rates = []
            for seed in proto.seeds:
                model = by_run.get(proto.run_name(variant, seed))
                if model is None:
                    lines.append(f"| {label} | {mask} | {seed} | not run |")
                    continue
                rates.append(100 * model["total"])
                lines.append(
                    f"| {label} | {mask} | {seed} | "
                    + " | ".join(f"{v:.0f}" for v in position_rates(model, positions))
                    + f" | {100 * model['total']:.1f} |"
                )
            if len(rates) > 1:
                lines.append(f"| {label} | {mask} | mean | | **{np.mean(rates):.1f}** |")
            if rates:
                totals[label] = rates
        lines += [""]
        if any(len(v) > 1 for v in totals.values()):
            lines += [spread_line(totals), ""]
    return lines


def variant_mask(out: Path, proto: Protocol, variant: Variant) -> str:
    from learning.config import Config

    config = Config.from_dict(expected_config(out, proto, variant, proto.seeds[0]))
    return "".join("1" if f else "0" for f in config.model.mask())


def diagnostics_section(out: Path, proto: Protocol, runs: list[Path], by_run: dict) -> list:
    from controllers.safety import COMMAND_JUMP

    shares = image_shares(out)
    demo_slope = demonstration_slope(proto.data_dir(out))
    lines = [
        "## Does the policy use the image? Diagnostics per run",
        "",
        "`theta_0 slope`: least-squares slope of the follower's base yaw during the approach "
        "(mean over 2-3 s) against the object position, over all rollouts. The demonstrations' "
        f"slope is **{demo_slope:.3f} rad per grid unit**; a policy that ignores the image and "
        "repeats one motion has slope 0. `image attribution`: mean over outputs of the largest "
        "image-feature entry of the row-normalised attribution matrix (1 = the image feature "
        "is the row's largest input). `guard (jump)`: command-jump interventions of the "
        "command guard per rollout, in failed / successful rollouts.",
        "",
        "| run | epochs | best val | last val | theta_0 slope | image attribution | "
        "guard (jump) failed / ok | success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        model = by_run[run.name]
        history = run_history(run)
        values: dict[float, list[float]] = {}
        jumps = {True: [], False: []}
        for row in model["rollouts"]:
            feats = np.load(out / "rollouts" / run.name / row["rollout"])["features"]
            values.setdefault(row["position"], []).append(positional_response(feats))
            jumps[bool(row["lifted"])].append(row["guard_events"].get(COMMAND_JUMP, 0))
        slope = response_slope(values)
        jf = f"{np.mean(jumps[False]):.1f}" if jumps[False] else "-"
        jo = f"{np.mean(jumps[True]):.1f}" if jumps[True] else "-"
        lines.append(
            f"| {run.name} | {len(history)} | {min(r['val_loss'] for r in history):.4g} | "
            f"{history[-1]['val_loss']:.4g} | {slope:.3f} | "
            f"{shares.get(run.name, float('nan')):.2f}"
            f" | {jf} / {jo} | {100 * model['total']:.1f} % |"
        )
    lines += ["", f"## Attribution matrices (seed {proto.seeds[0]})", ""]
    for variant in proto.variants():
        name = proto.run_name(variant, proto.seeds[0])
        if not (out / "attribution" / f"{name}.png").exists():
            continue
        lines += [
            f"**{variant.label}** (`{name}`)",
            "",
            f"![attribution {name}](attribution/{name}.png)",
            "",
        ]
    lines += ["## Loss curves", "", "![loss curves](loss.png)", ""]
    analysis = out / "analysis.md"
    if analysis.exists():
        lines += [analysis.read_text().strip(), ""]
    lines += wall_time_lines(json.loads((out / "manifest.json").read_text()))
    return lines


def image_shares(out: Path) -> dict[str, float]:
    """Per run: the mean over outputs of the largest image-feature attribution."""
    return {
        p.stem: float(np.load(p)[:, 24:56].max(axis=1).mean())
        for p in (out / "attribution").glob("*.npy")
    }


# ------------------------------------------------------------------------------ report
def positional_response(features: np.ndarray, window=(100, 150)) -> float:
    """Mean follower theta_0 (base yaw, rad) over 50 Hz steps ``window`` (2-3 s: the approach
    above the object). A policy that ignores the image gives the same value at every position."""
    a, b = window
    return float(np.mean(features[a:b, 0]))


def response_slope(values: dict[float, list[float]]) -> float:
    """Least-squares slope of theta_0 against object position [rad per grid unit]."""
    xs = np.array([p for p, vs in values.items() for _ in vs])
    ys = np.array([v for vs in values.values() for v in vs])
    return float(np.polyfit(xs, ys, 1)[0]) if len(set(xs)) > 1 else float("nan")


def demonstration_slope(data: Path) -> float:
    from bilateral.storage import list_episodes, read_episode
    from learning.dataset import BuilderConfig, episode_sequences

    values: dict[float, list[float]] = {}
    for path in list_episodes(data / "episodes"):
        ep = read_episode(path)
        (x, *_), *_ = episode_sequences(ep, BuilderConfig(offsets=(0,)))
        values.setdefault(float(ep.attrs["object_position"]), []).append(positional_response(x))
    return response_slope(values)


def wall_time_lines(manifest: dict) -> list[str]:
    """The stage times of the folder, summed over its invocations, with a column per
    invocation that recorded its own (``stage_seconds``; older manifests have only the sum)."""
    stages = manifest["stages"]
    invocations = manifest.get("invocations", [])
    several = len(invocations) > 1
    columns = [
        (i, inv) for i, inv in enumerate(invocations, 1) if several and "stage_seconds" in inv
    ]
    header = "| stage | all invocations |" if several else "| stage | minutes |"
    rule = "|---|---|"
    for i, inv in columns:
        header += f" invocation {i} ({inv['started']}) |"
        rule += "---|"

    def cells(name: str | None) -> str:
        row = ""
        for _, inv in columns:
            own = inv["stage_seconds"]
            seconds = sum(own.values()) if name is None else own.get(name)
            row += " - |" if seconds is None else f" {seconds / 60:.1f} |"
        return row

    lines = ["## Wall time per stage", ""]
    if several:
        lines += [
            f"In minutes. The folder was run by {len(invocations)} invocations of the tool"
            " (`manifest.json`'s `invocations`): the first column sums them; an invocation"
            " that records its own stage times (`stage_seconds`) has a column of its own.",
            "",
        ]
    lines += [header, rule]
    lines += [f"| {k} | {v['seconds'] / 60:.1f} |{cells(k)}" for k, v in stages.items()]
    total = sum(v["seconds"] for v in stages.values()) / 60
    lines += [f"| total | {total:.1f} |{cells(None)}", ""]
    return lines
