"""A plant that differs from the controller's model: seeded mass/inertia errors, scaled friction,
a one-tick actuation delay and torque noise (sim.scene.PlantMismatch), in real MuJoCo sessions
with the nominal Pinocchio model in the controller."""

import mujoco
import numpy as np
import pytest

from bilateral.collect import run_demonstration
from bilateral.operator import JointImpedanceOperator
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.task import START_POSE
from controllers.params import HARDWARE_FRICTION_SHARE, ControllerParams
from sim import GRID_POSITIONS
from sim.scene import STATED_MISMATCH, PlantMismatch, Scene, SceneConfig


def _gravity(scene: Scene) -> np.ndarray:
    scene.reset(2.0, START_POSE, START_POSE)
    mujoco.mj_forward(scene.model, scene.data)
    return scene.data.qfrc_bias[scene._dof_idx[1]].copy()


def test_the_mismatch_really_changes_the_plant():
    exact, other = Scene(), Scene(SceneConfig(mismatch=STATED_MISMATCH))
    g0, g1 = _gravity(exact), _gravity(other)
    assert abs(g1[1] / g0[1] - 1.0) > 0.03  # shoulder pitch gravity torque differs
    dofs = exact._dof_idx.ravel()
    ratio = other.model.dof_frictionloss[dofs] / exact.model.dof_frictionloss[dofs]
    assert np.allclose(ratio[exact.model.dof_frictionloss[dofs] > 0], 1.5)
    # One tick of actuation delay: the motors get the previous tick's reference.
    delayed = Scene(SceneConfig(mismatch=PlantMismatch(actuation_delay_ticks=1)))
    torque = np.full((2, 8), 0.1)
    delayed.step(torque)
    assert not delayed.data.ctrl.any()
    delayed.step(np.zeros((2, 8)))
    assert np.allclose(delayed.data.ctrl, 0.1)
    delayed.reset()
    delayed.step(np.zeros((2, 8)))
    assert not delayed.data.ctrl.any()  # nothing of the last episode is still on its way
    with pytest.raises(ValueError, match="mass_spread"):
        Scene(SceneConfig(mismatch=PlantMismatch(mass_spread=1.5)))


def test_teleoperation_succeeds_everywhere_with_the_stated_mismatch():
    session = BilateralSession(scene=Scene(SceneConfig(mismatch=STATED_MISMATCH)))
    recorder = EpisodeRecorder(20 * 500)
    rows = []
    for position in GRID_POSITIONS:
        for seed in (1, 2):
            m = run_demonstration(session, None, recorder, position, 1000 + seed).metrics
            rows.append(m)
            assert session.controller.safety.events == []
    assert np.mean([m["success_lifted"] for m in rows]) >= 0.95
    assert max(m["rms_position_error_rad"] for m in rows) < 0.01
    # Action and reaction: the exact plant gives 0.17-0.22 Nm (README: plant mismatch).
    assert max(m["rms_force_sum_Nm"] for m in rows) < 0.25


def test_letting_go_of_the_leader_in_stiff_contact_stays_bounded():
    obstacle = ((0.25, 0.0, 0.10), (0.06, 0.06, 0.025))  # a block under the follower's hand
    scene = Scene(SceneConfig(obstacle=obstacle, mismatch=STATED_MISMATCH))
    session = BilateralSession(scene)
    session.reset(2.0, START_POSE, START_POSE)
    push = session.dynamics[0].tcp_jacobian(START_POSE).T @ np.array([0, 0, -8.0, 0, 0, 0])
    hold = JointImpedanceOperator(
        lambda t: (START_POSE, np.zeros(8)),
        stiffness=np.array([3.0, 0, 0, 0, 1.0, 0, 1.0, 1.0]),
        damping=np.array([0.3, 0.5, 0, 0.3, 0.1, 0.1, 0.1, 0.1]),
    )

    class PushThenLetGo:  # presses the follower onto the block with 8 N, then lets go at 2 s
        def torque(self, t, q, v):
            return hold.torque(t, q, v) + push * min(1.0, t / 0.5) if t < 2.0 else np.zeros(8)

    speed, energy = [], []
    for k in range(3500):  # 2 s of contact, then 5 s hands-off
        session.tick(PushThenLetGo())
        if k == 999:
            assert session.scene.tcp_position(1)[2] < 0.15  # on the block
        if k >= 1000:
            v = session.scene.true_velocities()[:, :7]
            speed.append(np.abs(v).max())
            energy.append(0.5 * float(v.ravel() @ v.ravel()))
    # The release bounces the pair off the block (0.6 rad/s), then friction settles it; the
    # exact plant, whose friction the observer cancels completely, floats off at ~3 rad/s.
    assert max(speed) < 1.0 and max(speed[-1000:]) < 0.2, (max(speed), max(speed[-1000:]))
    assert max(energy[-500:]) < 1e-3
    assert session.controller.safety.events == []
    assert session.scene.tcp_position(1)[2] < 0.3  # it did not fly off the block


@pytest.mark.parametrize("friction", [0.5, 1.5])
def test_the_hardware_preset_teleoperates_plants_with_other_friction_and_a_tick_of_delay(friction):
    """results/hardware_friction: with the simulation preset a plant with half the friction
    lifts 13 of 22; the hardware preset (a quarter of the modelled friction left in tau^res)
    lifts every one, with the bus's tick of delay."""
    plant = PlantMismatch(friction_scale=friction, actuation_delay_ticks=1)
    params = ControllerParams.preset("hardware")
    session = BilateralSession(scene=Scene(SceneConfig(mismatch=plant)), params=params)
    recorder = EpisodeRecorder(20 * 500)
    lifted = [
        run_demonstration(session, None, recorder, p, 1001).metrics["success_lifted"]
        for p in GRID_POSITIONS
    ]
    assert sum(lifted) == len(GRID_POSITIONS)
    base = ControllerParams.preset("simulation")
    assert np.allclose(params.coulomb, base.coulomb * HARDWARE_FRICTION_SHARE)
    assert np.allclose(params.Kp, base.Kp)
