"""Linear analysis: the default gains are stable, and the CLI writes its report."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bilateral.analysis import JOINTS, joint_models
from controllers.linear_model import bilateral_pair, is_stable
from controllers.params import BILATERAL_PRESETS


@pytest.mark.parametrize("preset", BILATERAL_PRESETS)
def test_default_gains_are_stable(preset):
    from controllers.params import ControllerParams

    for j, model in enumerate(joint_models(ControllerParams.preset(preset))):
        if j not in JOINTS:
            continue
        assert is_stable(bilateral_pair(model)), (preset, j)
        damping = 2.0 * np.sqrt(300.0 * model.J_actual)
        assert is_stable(bilateral_pair(model, 0.0, 300.0, damping)), (preset, j)


def test_a_long_delay_destabilises_the_pan_joint():
    from controllers.params import ControllerParams

    model = joint_models(ControllerParams.preset("simulation"))[0]
    assert is_stable(bilateral_pair(model, 0.005))
    assert not is_stable(bilateral_pair(model, 0.060))


def test_analysis_cli_writes_the_report(tmp_path):
    result = subprocess.run(
        [sys.executable, "tools/analyze_bilateral.py", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "wrote" in result.stdout
    report = json.loads((tmp_path / "analysis.json").read_text())
    sim = report["presets"]["simulation"]
    assert set(sim) == {"pan", "tilt", "elbow", "fore", "wrist_pitch", "wrist_roll", "gripper"}
    for joint in sim.values():
        assert joint["stable_free"] and joint["stable_contact"]
        assert 0 < joint["delay_margin_free_s"] <= 0.2
        assert joint["slowest_pole_free"] < 0
    # Why the reference gains leave stick-slip: Coulomb friction / position stiffness.
    ref = report["presets"]["reference"]
    assert ref["wrist_roll"]["coulomb_over_stiffness_rad"] > 0.4
    assert sim["wrist_roll"]["coulomb_over_stiffness_rad"] < 0.12
    for name in ("bode_position.png", "bode_force.png"):
        assert (tmp_path / name).stat().st_size > 10_000
