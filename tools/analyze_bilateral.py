"""Linear analysis of the 4-channel bilateral pair, joint by joint, with python-control.

    python tools/analyze_bilateral.py --out DIR [--preset simulation] [--contact-stiffness 300]

Writes DIR/analysis.json (per joint and per gain preset: closed-loop poles, stability in free
motion and in contact, gain and phase margins of the loop broken at the follower's torque, the
round-trip communication delay margin, and the position stiffness that the servos' Coulomb
friction acts against) and DIR/bode_position.png, DIR/bode_force.png for the chosen preset.
The model is controllers.linear_model: nominal inertias, DOB as acceleration control, the
pseudo-derivative and observer filters, a one-tick sample-and-hold delay, Pade link delays.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from bilateral.analysis import JOINTS, contact_damping, joint_models
from controllers.linear_model import analyse_joint
from controllers.params import BILATERAL_PRESETS, ControllerParams
from robot_model import spec

OMEGA = np.logspace(-1, np.log10(2000.0), 300)  # rad/s


def analyse(preset: str, contact_stiffness: float) -> dict:
    params = ControllerParams.preset(preset)
    out = {}
    for j, model in enumerate(joint_models(params)):
        if j not in JOINTS:
            continue
        damping = contact_damping(model, contact_stiffness)
        result = analyse_joint(model, contact_stiffness, damping, OMEGA)
        result["coulomb_over_stiffness_rad"] = float(
            params.coulomb[j] / result["position_stiffness_Nm_per_rad"]
        )
        out[spec.JOINT_LABELS[j]] = result
    return out


def _bode(path: Path, results: dict, key: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for label, r in results.items():
        resp = r[key]
        ax_mag.semilogx(OMEGA, 20 * np.log10(np.abs(resp)), label=label)
        ax_phase.semilogx(OMEGA, np.degrees(np.unwrap(np.angle(resp))), label=label)
    ax_mag.set_ylabel("magnitude [dB]")
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_xlabel("frequency [rad/s]")
    ax_mag.set_title(title)
    ax_mag.grid(True, which="both", alpha=0.3)
    ax_phase.grid(True, which="both", alpha=0.3)
    ax_mag.legend(fontsize=8, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument(
        "--preset",
        choices=BILATERAL_PRESETS,
        default="simulation",
        help="gain preset plotted in the Bode figures (both are analysed)",
    )
    parser.add_argument(
        "--contact-stiffness",
        type=float,
        default=300.0,
        help="environment stiffness of the contact case [Nm/rad]",
    )
    args = parser.parse_args(argv)
    if not args.contact_stiffness > 0:
        parser.error("--contact-stiffness must be > 0")
    args.out.mkdir(parents=True, exist_ok=True)
    results = {name: analyse(name, args.contact_stiffness) for name in BILATERAL_PRESETS}
    _bode(
        args.out / "bode_position.png",
        results[args.preset],
        "_bode_position",
        f"position tracking theta_f / theta_l, free motion ({args.preset} gains)",
    )
    _bode(
        args.out / "bode_force.png",
        results[args.preset],
        "_bode_force",
        f"force transmission -tau_env / tau_op, contact ({args.preset} gains)",
    )
    report = {
        "contact_stiffness_Nm_per_rad": args.contact_stiffness,
        "presets": {
            name: {j: {k: v for k, v in r.items() if not k.startswith("_")} for j, r in res.items()}
            for name, res in results.items()
        },
    }
    (args.out / "analysis.json").write_text(json.dumps(report, indent=1) + "\n")
    print(
        f"{'preset':<11}{'joint':<12}{'stable':>7}{'PM[deg]':>9}{'GM[dB]':>8}"
        f"{'delay margin[ms]':>18}{'Fc/stiff[rad]':>14}"
    )
    for name, res in results.items():
        for j, r in res.items():
            gm = "inf" if r["gain_margin_db"] is None else f"{r['gain_margin_db']:.1f}"
            pm = "inf" if r["phase_margin_deg"] is None else f"{r['phase_margin_deg']:.0f}"
            dm = min(r["delay_margin_free_s"], r["delay_margin_contact_s"]) * 1e3
            ok = r["stable_free"] and r["stable_contact"]
            print(
                f"{name:<11}{j:<12}{str(ok):>7}{pm:>9}{gm:>8}{dm:>18.1f}"
                f"{r['coulomb_over_stiffness_rad']:>14.4f}"
            )
    print(f"wrote {args.out / 'analysis.json'}, bode_position.png, bode_force.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
