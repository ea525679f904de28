"""The force task: a pad of unknown height to wipe (sim.wipe, bilateral.tasks.wipe), in MuJoCo
with the bilateral pair."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from bilateral.session import BilateralSession
from bilateral.task import START_POSE
from bilateral.tasks.wipe.operator import WipeOperator, demo_force, run_wipe
from controllers.hybrid import HybridController
from controllers.params import ControllerParams
from robot_model import spec
from robot_model.dynamics import ArmDynamics
from robot_model.kinematics import solve_ik, top_down_rotation
from sim.scene import Scene, SceneConfig
from sim.wipe import (
    EVAL_HEIGHTS,
    InkTracker,
    WipeError,
    WipePad,
    check_force,
    set_pad_height,
)

PAD = WipePad()


@pytest.fixture(scope="module")
def session():
    return BilateralSession(scene=Scene(SceneConfig(wipe_pad=PAD)))


def pad_top_in_world(scene) -> float:
    geom = scene.model.geom("wipe_pad").id
    return float(scene.data.geom_xpos[geom][2] + scene.model.geom_size[geom][2])


def test_the_height_moves_the_surface_and_survives_a_reset():
    scene = Scene(SceneConfig(wipe_pad=PAD))
    for height in (-0.01, 0.0, 0.025, 0.05):
        set_pad_height(scene, PAD, height)
        scene.reset()
        mujoco.mj_forward(scene.model, scene.data)
        assert pad_top_in_world(scene) == pytest.approx(PAD.nominal_top_m + height, abs=1e-9)


def test_a_scene_without_a_pad_is_the_pick_and_place_scene():
    from sim.scene import scene_mjcf

    assert "wipe_pad" not in scene_mjcf(SceneConfig())
    assert "follower_wiper" in scene_mjcf(SceneConfig(wipe_pad=PAD))


def _press_along(
    scene, height: float, xs: np.ndarray, depth_m: float, erase_n: float = 1.5
) -> InkTracker:
    """Drive the follower's wiper (stiff PD, gravity compensated) over ``xs`` at ``depth_m``
    into the pad; the tracker's record."""
    dyn = ArmDynamics()
    set_pad_height(scene, PAD, height)
    q0 = START_POSE.copy()
    q0[spec.GRIPPER] = spec.LOWER_LIMIT[spec.GRIPPER]
    scene.reset(2.0, q0, q0)
    scene.object_qpos[:3] = (0.45, -0.32, 0.025)
    mujoco.mj_forward(scene.model, scene.data)
    ink = InkTracker(scene, PAD, erase_n)
    z = PAD.top(height) + PAD.wiper_below_tcp_m - depth_m
    kp = np.array([60, 120, 60, 60, 20, 20, 10, 2.0])
    q = q0
    path = [xs[0]] * 12 + list(xs) + [xs[-1]] * 8  # settle onto the first point, dwell at the end
    for x in path:
        q = solve_ik(dyn, np.array([x, 0.0, z]), top_down_rotation(0.0), q)
        for _ in range(25):
            qf, vf = scene.true_angles()[1], scene.true_velocities()[1]
            tau = dyn.gravity(qf) + kp * (q - qf) - 0.1 * kp * vf
            scene.step(np.stack([dyn.gravity(scene.true_angles()[0]), tau]))
            ink.update()
    return ink


def test_a_known_trajectory_erases_the_cells_it_presses_and_no_others():
    scene = Scene(SceneConfig(wipe_pad=PAD))
    cell = PAD.stroke_length_m / PAD.cells
    # press along the first half of the stroke only (cells 0-9), from the cell's middle
    xs = PAD.stroke_start_x + cell * (0.5 + np.linspace(0, 9, 19))
    ink = _press_along(scene, 0.02, xs, depth_m=0.005)
    assert ink.erased[:10].all() and not ink.erased[10:].any()
    # the PD presses the wiper a few mm in; the force is the spring's, 1000 N/m x compression
    compression = -scene.data.qpos[scene.model.joint("wipe_pad_slide").qposadr[0]]
    assert 1.5 < ink.forces[-1] < 8.0
    assert ink.forces[-1] == pytest.approx(PAD.stiffness_n_per_m * compression, rel=0.03)
    hover = _press_along(scene, 0.02, xs, depth_m=-0.003)  # 3 mm above: no contact
    assert not hover.erased.any() and max(hover.forces) == 0.0
    light = _press_along(scene, 0.02, xs, depth_m=0.005, erase_n=12.0)  # under the threshold
    assert not light.erased.any() and 0.5 < max(light.forces) < 12.0


def test_the_operator_feels_contact_at_the_pad_and_not_before(session):
    original = WipeOperator.torque
    for height in (0.0, 0.04):
        log = []

        def torque(self, t, q, v, log=log):
            tau = original(self, t, q, v)
            log.append((self.phase, self.z_tool))
            return tau

        WipeOperator.torque = torque
        try:
            result = run_wipe(session, PAD, height, 3.0)
        finally:
            WipeOperator.torque = original
        first_press = next(k for k, (phase, _) in enumerate(log) if phase == "press")
        first_touch = int(np.argmax(np.array(result.forces) > 0.05))
        assert result.contact_detected
        # detected within 150 ms of the first touch (a hand's reaction; the soft pad builds
        # 20 N/s at the descent's 2 cm/s), before the pad carries 2 N, never before the touch
        assert 0 <= first_press - first_touch <= 75, (first_touch, first_press)
        assert result.forces[first_press] < 2.0
        contact_tool_z = PAD.top(height) + PAD.wiper_below_tcp_m
        assert log[first_press][1] == pytest.approx(contact_tool_z, abs=0.006)


def test_the_operator_parks_above_its_start_when_told(session):
    """WipeTiming.park_rise_m: the retreat ends that far above the start point and rests there
    for rest_s; the wipe itself is the same wipe (its stroke's forces, tick for tick)."""
    from dataclasses import replace

    from bilateral.tasks.wipe.operator import WipeTiming

    force = demo_force(1000)
    base = run_wipe(session, PAD, 0.02, force, seed=1000)
    parked = run_wipe(session, PAD, 0.02, force, seed=1000,
                      timing=replace(WipeTiming(), rest_s=1.0, park_rise_m=0.04))  # fmt: skip
    assert parked.success(force)
    np.testing.assert_array_equal(_stroke_forces(parked), _stroke_forces(base))
    rest = np.array(parked.phases) == "rest"
    assert rest.sum() == pytest.approx(500, abs=2) and np.array(base.phases).tolist().count(
        "rest"
    ) == pytest.approx(200, abs=2)
    z_start, z_end = parked.tool_xz[0, 1], parked.tool_xz[-1, 1]
    assert z_end - z_start == pytest.approx(0.04, abs=0.004)
    assert abs(base.tool_xz[-1, 1] - z_start) < 0.004
    with pytest.raises(ValueError, match="park_rise_m = 0.2: expected 0..0.08 m"):
        run_wipe(session, PAD, 0.02, force, timing=replace(WipeTiming(), park_rise_m=0.2))


def _stroke_forces(result) -> np.ndarray:
    return result.forces[np.array(result.phases) == "stroke"]


@pytest.mark.parametrize("height", [EVAL_HEIGHTS[0], 0.02, EVAL_HEIGHTS[-1]])
def test_the_operator_wipes_at_the_ends_and_the_middle_of_the_range(session, height):
    force = demo_force(1000)
    result = run_wipe(session, PAD, height, force, seed=1000)
    assert result.success(force), result.as_dict(force)
    # the contact holds along the whole stroke, without chatter (the admittance of 0.02
    # m/(N s) lifts off at the stroke's start: 1.7-3.9 % of the stroke without contact)
    stroke = _stroke_forces(result)
    assert np.mean(stroke < 0.1 * force) <= 0.005
    assert np.std(stroke) < 0.15 * force and result.no_contact_fraction < 0.07
    # the felt force is regulated at F*; the hand's resting baseline holds some static
    # friction, so the pad gets less
    assert 0.6 * force < result.mean_stroke_force_n < 1.1 * force
    assert result.peak_force_n < 1.5 * force


def test_the_spring_pad_is_as_stiff_as_it_says():
    """3 N on the pad's top compress it 3 mm (1000 N/m); 6 N, 6 mm; at rest it stays at its
    height (gravity-compensated)."""
    scene = Scene(SceneConfig(wipe_pad=PAD))
    set_pad_height(scene, PAD, 0.02)
    scene.reset()
    top = scene.model.body("wipe_pad_top").id
    slide = scene.model.joint("wipe_pad_slide").qposadr[0]
    for push_n in (0.0, 3.0, 6.0):
        scene.data.xfrc_applied[top, 2] = -push_n
        for _ in range(1000):
            mujoco.mj_step(scene.model, scene.data)
        assert scene.data.qpos[slide] == pytest.approx(-push_n / PAD.stiffness_n_per_m, abs=5e-5)
    assert PAD.damping() == pytest.approx(2 * np.sqrt(1000.0))
    assert "wipe_pad_slide" not in scene_mjcf_text(WipePad(model="contact"))


def scene_mjcf_text(pad: WipePad) -> str:
    from sim.scene import scene_mjcf

    return scene_mjcf(SceneConfig(wipe_pad=pad))


def test_on_a_pad_made_soft_by_contact_parameters_the_stroke_chatters():
    """The diagnosis the spring pad answers: MuJoCo's solref -1000 is far stiffer than 1000
    N/m against the wiper, and the force loop bounces on it (a third of the stroke)."""
    pad = WipePad(model="contact")
    session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
    force = demo_force(1000)
    result = run_wipe(session, pad, 0.02, force, seed=1000)
    assert np.mean(_stroke_forces(result) < 0.1 * force) > 0.25
    assert result.no_contact_fraction > 0.25


def test_the_position_controller_holds_a_pose_against_a_push_where_the_4_channel_law_yields():
    deflection = {}
    for preset in ("position", "simulation"):
        scene = Scene()
        scene.reset(2.0, START_POSE, START_POSE)
        follower = HybridController(ControllerParams.preset(preset), n_arms=1,
                                    dynamics=[ArmDynamics()])  # fmt: skip
        follower.reset(scene.measured_angles()[1:])
        push = np.zeros(8)
        push[1] = 1.5  # Nm on the shoulder tilt, as a hand would
        held = START_POSE[None]
        for _ in range(750):
            follower.observe(scene.measured_angles()[1:])
            tau = follower.control(held, np.zeros((1, 8)), np.zeros((1, 8)))[0]
            scene.step(np.stack([np.zeros(8), tau]), follower_external=push)
        deflection[preset] = abs(scene.true_angles()[1, 1] - START_POSE[1])
    assert deflection["position"] < 0.01  # holds
    assert deflection["simulation"] > 5 * deflection["position"]  # a zero force command yields


def test_bad_wiping_options_are_clear_errors(session):
    with pytest.raises(WipeError, match=r"pad height 0.06 m: expected -0.01..0.05"):
        run_wipe(session, PAD, 0.06, 3.0)
    with pytest.raises(WipeError, match=r"target force -1.0 N: expected > 0"):
        run_wipe(session, PAD, 0.0, -1.0)
    with pytest.raises(WipeError, match="target force nan"):
        check_force(float("nan"))
    with pytest.raises(WipeError, match="pad model 'foam'"):
        Scene(SceneConfig(wipe_pad=WipePad(model="foam")))
    with pytest.raises(WipeError, match="a spring pad needs stiffness_n_per_m"):
        Scene(SceneConfig(wipe_pad=WipePad(stiffness_n_per_m=None)))
    with pytest.raises(WipeError, match="stiffness_n_per_m -5"):
        SceneConfig(wipe_pad=WipePad(stiffness_n_per_m=-5)) and Scene(
            SceneConfig(wipe_pad=WipePad(stiffness_n_per_m=-5))
        )


def test_policy_signals_mask_what_goes_in_and_what_comes_out():
    """A position policy cannot see tau^res; neither it nor a force-input policy commands force."""
    import torch

    from learning.chunked import ChunkedConfig, ChunkedTransformer

    torch.manual_seed(0)
    x = torch.randn(3, 24)
    images = torch.randint(0, 255, (3, 64, 64, 3), dtype=torch.uint8)
    changed = x.clone()
    changed[:, 16:] += 5.0  # another tau^res
    out = {}
    for signals in ("bilateral", "position", "force-input"):
        torch.manual_seed(1)
        model = ChunkedTransformer(ChunkedConfig(signals=signals, d_model=32, heads=2,
                                                 feedforward=64, chunk=4))  # fmt: skip
        model.eval()
        a, b = model.predict_chunk(x, images), model.predict_chunk(changed, images)
        out[signals] = (a, b)
    a, b = out["bilateral"]
    assert not torch.allclose(a, b) and a[..., 16:].abs().sum() > 0
    a, b = out["position"]
    assert torch.equal(a, b) and not a[..., 16:].any()
    a, b = out["force-input"]
    assert not torch.allclose(a[..., :16], b[..., :16]) and not a[..., 16:].any()
    with pytest.raises(ValueError, match="signals must be one of"):
        ChunkedConfig(signals="torque").validate()


def test_a_position_policy_runs_the_wipe_under_position_control(tmp_path):
    """The plumbing end to end on two demonstrations and a smoke-sized policy: collected
    episodes (bilateral-collect --task wipe) train, the rollout picks the position preset from
    the checkpoint's signals."""
    import json

    from bilateral.collect import main as collect
    from learning.runner import load_policy
    from learning.train import main as train
    from learning.wipe_rollout import run_wipe_policy

    args = ["--task", "wipe", "--out", str(tmp_path / "data"), "--heights", "0", "2",
            "--per-height", "1", "--val-per-height", "0", "--seed", "3",
            "--no-progress"]  # fmt: skip
    assert collect(args) == 0
    summary = json.loads((tmp_path / "data" / "summary.json").read_text())
    assert [c["success"] for c in summary["by_height"].values()] == [1, 1]
    assert [e["height_m"] for e in summary["episodes"]] == [0.0, 0.02]
    config = tmp_path / "position.toml"
    config.write_text(
        '[model]\nsignals = "position"\n[train]\nepochs = 1\nsamples_per_epoch = 64\n'
    )
    assert (
        train(
            [
                "--family",
                "chunked",
                "--preset",
                "smoke",
                "--config",
                str(config),
                "--data",
                str(tmp_path / "data"),
                "--out",
                str(tmp_path / "run"),
                "--no-progress",
            ]
        )
        == 0
    )
    policy, state = load_policy(tmp_path / "run" / "best.pt")
    report = run_wipe_policy(policy, state, 0.01, 7)
    assert report["signals"] == "position" and report["controller"] == "position preset"
    assert set(report) >= {"success", "erased_fraction", "peak_force_n", "no_contact_fraction"}
    assert len(report["force_n_every_10_ticks"]) == state["seq_len"]
    assert report["policy_steps"] == state["seq_len"] and report["horizon_scale"] == 1.0
    # A longer horizon only lengthens the rollout: the same rollout, then more of it.
    longer = run_wipe_policy(policy, state, 0.01, 7, horizon_scale=1.5)
    steps = -(-3 * state["seq_len"] // 2)
    assert longer["policy_steps"] == steps and len(longer["force_n_every_10_ticks"]) == steps
    assert longer["force_n_every_10_ticks"][: state["seq_len"]] == report["force_n_every_10_ticks"]
    assert report["pad_stiffness_n_per_m"] == 1000.0
    # the evaluation's job: a pad of another stiffness reaches the rollout's scene
    from learning.wipe_eval import _one

    softer = _one((str(tmp_path / "run" / "best.pt"), 0.01, 7, 0.2, 500.0))
    assert softer["pad_stiffness_n_per_m"] == 500.0 and softer["policy_steps"] < steps


def test_the_wipe_evaluation_refuses_to_resume_with_other_settings(tmp_path, capsys):
    """bilateral-eval --task wipe --resume reads a cached rollout back only if it was run with
    the same horizon, stiffness, seed and checkpoint; otherwise exit 2, nothing written."""
    import json

    from learning.evaluate import main as evaluate
    from learning.wipe_rollout import rollout_steps
    from robot_model.seeds import wipe_trial_seed
    from sim.wipe import height_index

    policy = Path(__file__).parents[1] / "results/wipe_contact/models/recipe-bilateral-s1.pt"
    assert height_index(-0.005) == 0 and height_index(-0.01) == -1 and height_index(0.05) == 11
    assert wipe_trial_seed(0, height_index(0.05), 2) == 51_102  # the records' evaluation seeds
    assert wipe_trial_seed(1, height_index(-0.01), 0) == 69_900  # the validation's
    (tmp_path / "eval" / "rollouts").mkdir(parents=True)
    row = {"height_m": -0.005, "seed": 50_000, "success": False, "horizon_scale": 1.0,
           "pad_stiffness_n_per_m": 1000.0}  # fmt: skip
    (tmp_path / "eval" / "rollouts" / "h00_t0.json").write_text(json.dumps(row))
    args = ["--task", "wipe", "--policy", str(policy), "--out", str(tmp_path / "eval"),
            "--trials", "1", "--heights", "-0.5", "--resume", "--no-progress"]  # fmt: skip
    refused = {
        "another --horizon-scale (1.0, not 1.5)": ["--horizon-scale", "1.5"],
        "another --stiffness (1000.0, not 500.0)": ["--stiffness", "500"],
        "another --seed (50000, not 70000)": ["--seed", "1"],
    }
    for message, extra in refused.items():
        assert evaluate([*args, *extra]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "eval" / "success.json").exists()
    usage = {
        "--horizon-scale 0.0: expected 0.1..10": ["--horizon-scale", "0"],
        "--stiffness 50.0: expected 100..10000 N/m": ["--stiffness", "50"],
        "--heights: pad height 0.055 m: expected -0.01..0.05 m": ["--heights", "5.5"],
        "--positions: not for --task wipe (its grid is --heights)": ["--positions", "1"],
        "--heights, --stiffness and --horizon-scale are for --task wipe": ["--task", "pick-place"],
    }
    for message, extra in usage.items():
        with pytest.raises(SystemExit) as exit_info:
            evaluate([*args, *extra])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err, message
    assert rollout_steps(595, 1.5) == 893 and rollout_steps(595, 1.0) == 595
    with pytest.raises(ValueError, match="horizon scale nan"):
        rollout_steps(595, float("nan"))


def test_bilateral_eval_task_wipe_gives_the_recorded_rows(tmp_path):
    """The committed recipe checkpoint, rolled out through bilateral-eval --task wipe, gives the
    rows results/wipe_contact/eval6/bilateral-s1 recorded before the one follower loop
    (bilateral.drive): rollout for rollout (two rollouts in one worker: the policy loaded
    once)."""
    import json

    from learning.evaluate import main as evaluate

    root = Path(__file__).parents[1] / "results/wipe_contact"
    recorded = json.loads((root / "eval6/bilateral-s1/success.json").read_text())["rollouts"]
    args = ["--task", "wipe", "--policy", str(root / "models/recipe-bilateral-s1.pt"), "--out",
            str(tmp_path / "eval"), "--trials", "1", "--heights", "0", "4.5",
            "--horizon-scale", "1.5", "--no-progress"]  # fmt: skip
    assert evaluate(args) == 0
    rows = json.loads((tmp_path / "eval" / "success.json").read_text())["rollouts"]
    assert [r["seed"] for r in rows] == [50_100, 51_000]
    for row in rows:
        assert row == next(r for r in recorded if r["seed"] == row["seed"])
    assert "| recipe-bilateral-s1.pt (eval) |" in (tmp_path / "eval" / "success.md").read_text()


@pytest.mark.research
def test_the_wipe_report_counts_what_each_policy_did(tmp_path, monkeypatch):
    """Success per height and the failure figures, from success.json's rows: a rollout over
    3 F* (9 N) and one that never touched (< 0.5 N) are counted once each."""
    import json

    from learning.wipe_eval import summarise
    from tools.research.wipe_report import main as report

    monkeypatch.setenv("MPLBACKEND", "Agg")
    rows = []
    for i, height in enumerate(EVAL_HEIGHTS):
        peak = {0: 0.2, 1: 9.5}.get(i, 4.0)  # height 0 untouched, height 1 over 3 F*
        rows.append({"height_m": height, "seed": i, "success": i >= 2, "erased_fraction": 0.5,
                     "peak_force_n": peak, "rms_force_error_n": 2.0, "no_contact_fraction": 0.25,
                     "mean_stroke_force_n": 3.0 + 0.1 * i})  # 0.1 N a 0.5 cm step  # fmt: skip
    (tmp_path / "eval").mkdir()
    summary = {"policy": "p.pt", **summarise(rows, 1), "rollouts": rows}
    (tmp_path / "eval" / "success.json").write_text(json.dumps(summary))
    (tmp_path / "eval" / "rollouts").mkdir()
    assert report(["--eval", f"b={tmp_path / 'eval'}", "--out", str(tmp_path / "r")]) == 0
    table = (tmp_path / "r" / "table.md").read_text().splitlines()
    assert table[2] == "| b (eval) | 0 | 0 | " + " | ".join(["100"] * 9) + " | 81.8 | +0.20 |"
    assert table[-1] == "| b (eval) | 0.50 | 1 | 1 | 2.0 | 0.25 |"
    assert (tmp_path / "r" / "force_by_height.png").stat().st_size > 0


def test_the_wipe_selection_rule_ranks_wipes_ink_epoch_seed_and_not_the_order():
    from learning.wipe_select import rank_wipe_candidates

    def report(successes, erased):
        return {"rollouts": [{"success": s, "erased_fraction": erased} for s in successes]}

    def state(epoch, seed):
        return {"epoch": epoch, "config": {"train": {"seed": seed}}}

    reports = {"a.pt": report([1, 1, 0], 0.9), "b.pt": report([1, 0, 1], 0.95),
               "c.pt": report([1, 1, 1], 0.5), "d.pt": report([1, 0, 1], 0.95),
               "e.pt": report([0, 1, 1], 0.95)}  # fmt: skip
    states = {"a.pt": state(19, 0), "b.pt": state(13, 0), "c.pt": state(11, 2),
              "d.pt": state(17, 1), "e.pt": state(17, 0)}  # fmt: skip
    ranked = [r["path"] for r in rank_wipe_candidates(reports, states)]
    # c: most wipes; b, d, e tie on wipes and ink: the later epoch (17), then the lower seed
    assert ranked == ["c.pt", "e.pt", "d.pt", "b.pt", "a.pt"]
    backwards = dict(reversed(list(reports.items())))
    assert [r["path"] for r in rank_wipe_candidates(backwards, states)] == ranked
    with pytest.raises(ValueError, match="different numbers of rollouts"):
        rank_wipe_candidates({"a.pt": report([1], 1.0), "b.pt": report([1, 1], 1.0)}, {})


def test_bilateral_select_task_wipe_validates_at_the_validation_seeds(tmp_path, capsys):
    """Each candidate wipes at seed 1 (70,000 + ...), never the evaluation's seed 0."""
    import json
    import shutil

    from learning.selection import main as select

    committed = Path(__file__).parents[1] / "results/wipe_contact/models/recipe-bilateral-s1.pt"
    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    shutil.copy(committed, a)
    shutil.copy(committed, b)
    args = ["--task", "wipe", "--policy", str(b), str(a), "--heights", "2", "--trials", "1",
            "--horizon-scale", "0.2", "--out", str(tmp_path / "sel"), "--no-progress"]  # fmt: skip
    assert select(args) == 0
    chosen = json.loads((tmp_path / "sel" / "selection.json").read_text())
    assert chosen["seed"] == 1 and [r["path"] for r in chosen["ranking"]] == [str(a), str(b)]
    rows = json.loads((tmp_path / "sel" / "a" / "success.json").read_text())["rollouts"]
    assert [r["seed"] for r in rows] == [70_500]
    assert capsys.readouterr().out.strip().endswith(str(a))
    for bad, message in ((["--seed", "0"], "--seed 0 is the evaluation's"),
                         (["--positions", "1"], "--positions: not for --task wipe")):  # fmt: skip
        with pytest.raises(SystemExit) as exit_info:
            select([*args, "--force", *bad])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err


def test_bilateral_collect_task_wipe_refuses_what_the_task_does_not_take(tmp_path, capsys):
    """Options of pick-and-place or of the arms are usage errors under --task wipe (exit 2,
    nothing written), as are heights off the pad's range and --heights without --task wipe."""
    from bilateral.collect import main as collect

    out = tmp_path / "data"
    usage = {
        "--positions, --detour-probability: not for --task wipe": [
            "--positions", "1", "--detour-probability", "0.5"],
        "--heights: pad height 0.06 m: expected -0.01..0.05 m": ["--heights", "6"],
        "--val-per-position must be between 0 and --per-position": [
            "--per-height", "1", "--val-per-height", "2"],
    }  # fmt: skip
    for message, extra in usage.items():
        with pytest.raises(SystemExit) as exit_info:
            collect(["--task", "wipe", "--out", str(out), *extra])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err, message
    with pytest.raises(SystemExit) as exit_info:
        collect(["--out", str(out), "--heights", "1"])
    message = "--heights, --rest-s and --park-rise-cm are for --task wipe"
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


def test_bilateral_run_task_wipe_is_one_rollout_of_the_evaluation(tmp_path, capsys):
    """bilateral-run --task wipe at a height and seed of the evaluation writes that
    evaluation's recorded row; options of pick-and-place or of the arms are usage errors."""
    import json

    from learning.autonomous import main as run

    root = Path(__file__).parents[1] / "results/wipe_contact"
    recorded = json.loads((root / "eval6/bilateral-s1/success.json").read_text())["rollouts"]
    args = ["--task", "wipe", "--policy", str(root / "models/recipe-bilateral-s1.pt")]
    report = tmp_path / "run.json"
    assert run([*args, "--height", "4.5", "--seed", "51000", "--horizon-scale", "1.5",
                "--json", str(report)]) == 0  # fmt: skip
    row = json.loads(report.read_text())
    expected = next(r for r in recorded if r["seed"] == 51_000)
    assert {k: row[k] for k in expected} == expected and expected["height_m"] == 0.045
    assert "height +4.5 cm: success" in capsys.readouterr().out
    usage = {
        "--task wipe needs --height CM": [],
        "--position, --video: not for --task wipe": ["--height", "1", "--position", "2",
                                                      "--video", str(tmp_path / "v.mp4")],
        "--height: pad height 0.07 m": ["--height", "7"],
    }  # fmt: skip
    for message, extra in usage.items():
        with pytest.raises(SystemExit) as exit_info:
            run([*args, *extra])
        assert exit_info.value.code == 2 and message in capsys.readouterr().err, message
    with pytest.raises(SystemExit) as exit_info:
        run(["--policy", "p.pt", "--height", "1"])
    assert "--height, --stiffness and --horizon-scale are for --task wipe" in (
        capsys.readouterr().err
    )
