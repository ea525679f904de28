"""A surface to wipe, of unknown height: the force-relevant task.

A pad on the table whose top lies ``height`` above its nominal top (demonstrations at 0-4 cm,
evaluation from -0.5 to 4.5 cm, Table I's layout). Along a 10 cm stroke on it lies "ink" in
cells; a cell is erased when the follower's hand presses on the pad there with a normal force
of at least half the target force, read from MuJoCo's contacts. At 64 x 64 one centimetre of
height is about one pixel: the camera barely shows it, the force tells it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

#: Heights of the demonstrations and of the evaluation [m] (Table I's 5 and 11 positions).
DEMO_HEIGHTS = (0.0, 0.01, 0.02, 0.03, 0.04)
EVAL_HEIGHTS = tuple(round(-0.005 + 0.005 * k, 4) for k in range(11))
#: Every height a pad may have [m]: the evaluation's, and 5 mm more each way for tests of
#: generalisation beyond it (-1 and 5 cm).
HEIGHT_RANGE = (-0.01, 0.05)


class WipeError(ValueError):
    """A wiping option out of range; the message names it and what was expected."""


#: How the pad's softness is modelled (sim.scene: the pad).
PAD_MODELS = ("spring", "contact")


@dataclass(frozen=True)
class WipePad:
    """The pad and its stroke (follower base frame, SI units).

    ``model = "spring"`` (default): the pad's top is a light block on a vertical spring and
    damper, ``stiffness_n_per_m`` and ``damping_n_s_per_m`` as a foam block (3 N at 3 mm), with
    ``travel_m`` of compression before it bottoms out. ``model = "contact"``: a fixed block whose
    softness is MuJoCo's contact parameters (``stiffness_n_per_m`` None: MuJoCo's default
    contact); its stiffness is not N/m (sim.scene), and the wiper chatters on it under force
    control: kept to compare against."""

    center_xy: tuple[float, float] = (0.27, 0.0)
    half_xy: tuple[float, float] = (0.09, 0.05)
    nominal_top_m: float = 0.03
    half_thickness_m: float = 0.06  # the block reaches into the table (they do not collide)
    stroke_start_x: float = 0.22
    stroke_length_m: float = 0.10
    cells: int = 20
    band_half_width_m: float = 0.015
    model: str = "spring"
    #: A compliant pad (a foam block): 1000 N/m, 3 N at 3 mm.
    stiffness_n_per_m: float | None = 1000.0
    #: None: 2 sqrt(K x 1 kg), critical for a 1 kg load [N s/m].
    damping_n_s_per_m: float | None = None
    #: The spring pad's moving top [kg] and how far it compresses before it bottoms out [m].
    moving_mass_kg: float = 0.05
    travel_m: float = 0.03
    #: Seeded placement perturbation of the pad, as for the object (max |dx|, |dy|) [m].
    perturbation_m: float = 0.003
    #: The wiper the follower holds (a ball on its gripper, below the closed fingers: one
    #: smooth contact point): its bottom lies this far below the tool point [m].
    wiper_radius_m: float = 0.012
    wiper_below_tcp_m: float = 0.025
    wiper_mass_kg: float = 0.01

    def validate(self) -> None:
        if not 0.0 < self.stroke_length_m <= 2 * self.half_xy[0]:
            raise WipeError("stroke_length_m must be > 0 and fit on the pad")
        if self.cells < 1:
            raise WipeError("cells must be >= 1")
        if self.model not in PAD_MODELS:
            raise WipeError(f"pad model {self.model!r}: expected one of {PAD_MODELS}")
        if self.stiffness_n_per_m is None and self.model == "spring":
            raise WipeError("a spring pad needs stiffness_n_per_m (N/m)")
        if self.stiffness_n_per_m is not None and not self.stiffness_n_per_m > 0:
            raise WipeError(f"stiffness_n_per_m {self.stiffness_n_per_m}: expected > 0 N/m")
        if self.damping_n_s_per_m is not None and not self.damping_n_s_per_m >= 0:
            raise WipeError(f"damping_n_s_per_m {self.damping_n_s_per_m}: expected >= 0 N s/m")
        if not (self.moving_mass_kg > 0 and 0 < self.travel_m <= 2 * self.half_thickness_m):
            raise WipeError("moving_mass_kg must be > 0 and travel_m within the block")

    def damping(self) -> float:
        """The pad's damping [N s/m] (the default for its stiffness when none is given)."""
        if self.damping_n_s_per_m is not None:
            return float(self.damping_n_s_per_m)
        return 2.0 * math.sqrt(float(self.stiffness_n_per_m or 0.0))

    def top(self, height: float) -> float:
        """The pad's top at ``height`` [m] above the nominal top (WipeError out of range)."""
        check_height(height)
        return self.nominal_top_m + height


def height_index(height: float) -> int:
    """The height's place [m] on the evaluation's 0.5 cm grid (0 = -0.5 cm; -1 = -1 cm, 11 = 5
    cm): the seeds of the 11 evaluation heights stay theirs, the others extend the grid."""
    return int(round((height - EVAL_HEIGHTS[0]) / 0.005))


def check_height(height: float) -> None:
    if not (math.isfinite(height) and HEIGHT_RANGE[0] - 1e-9 <= height <= HEIGHT_RANGE[1] + 1e-9):
        raise WipeError(
            f"pad height {height} m: expected {HEIGHT_RANGE[0]}..{HEIGHT_RANGE[1]} m (-1 to 5 cm)"
        )


def check_force(force_n: float) -> None:
    if not (math.isfinite(force_n) and 0.0 < force_n <= 20.0):
        raise WipeError(f"target force {force_n} N: expected > 0 and at most 20 N")


def set_pad_height(scene, pad: WipePad, height: float, offset_xy=(0.0, 0.0)) -> None:
    """Put the pad's top at ``pad.top(height)`` and its centre at ``center_xy + offset_xy``:
    now (data) and for every later reset (model); call mj_forward afterwards."""
    body = scene.model.body("wipe_pad_body")
    pos = (pad.center_xy[0] + offset_xy[0], pad.center_xy[1] + offset_xy[1],
           pad.top(height) - pad.half_thickness_m)  # fmt: skip
    body.pos[:] = pos
    scene.data.mocap_pos[int(body.mocapid[0])] = pos


def pad_offset(pad: WipePad, seed: int | None) -> np.ndarray:
    """The seeded (dx, dy) of the pad's placement [m]; zero for ``seed`` None."""
    if seed is None:
        return np.zeros(2)
    from robot_model import seeds

    rng = seeds.stream(seeds.episode_seed(seed, 7))
    return rng.uniform(-pad.perturbation_m, pad.perturbation_m, 2)


class InkTracker:
    """The ink cells of one stroke and the normal force of the hand on the pad, tick by tick.

    :meth:`update` after each physics step: the normal forces of every contact between a
    follower hand geom and the pad are summed; when the sum is at least ``erase_force_n`` the
    cell under their force-weighted centre (if within the stroke's band) is erased."""

    def __init__(self, scene, pad: WipePad, erase_force_n: float, offset_xy=(0.0, 0.0)) -> None:
        check_force(erase_force_n)
        self.scene, self.pad, self.erase_force_n = scene, pad, float(erase_force_n)
        self.start_x = pad.stroke_start_x + float(offset_xy[0])
        self.center_y = pad.center_xy[1] + float(offset_xy[1])
        self.pad_geom = mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_GEOM, "wipe_pad")
        if self.pad_geom < 0:
            raise WipeError("the scene has no wipe pad (SceneConfig(wipe_pad=WipePad()))")
        self.hand = scene._hand_geoms
        self._f = np.zeros(6)
        self.reset()

    def reset(self) -> None:
        self.erased = np.zeros(self.pad.cells, dtype=bool)
        self.forces: list[float] = []
        self.contact_x: list[float] = []

    def update(self) -> float:
        """Record this tick; the hand's normal force on the pad [N]."""
        d, m = self.scene.data, self.scene.model
        total, moment = 0.0, 0.0
        y_sum = 0.0
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self.pad_geom not in (g1, g2) or not ({g1, g2} & self.hand):
                continue
            mujoco.mj_contactForce(m, d, k, self._f)
            normal = abs(float(self._f[0]))
            total += normal
            moment += normal * float(c.pos[0])
            y_sum += normal * float(c.pos[1])
        self.forces.append(total)
        x = moment / total if total > 0 else math.nan
        self.contact_x.append(x)
        if total >= self.erase_force_n:
            y = y_sum / total
            if abs(y - self.center_y) <= self.pad.band_half_width_m:
                cell = math.floor((x - self.start_x) / self.cell_length)
                if 0 <= cell < self.pad.cells:
                    self.erased[cell] = True
        return total

    @property
    def cell_length(self) -> float:
        return self.pad.stroke_length_m / self.pad.cells

    def erased_fraction(self) -> float:
        return float(self.erased.mean())


def stroke_metrics(
    forces: np.ndarray,
    tool_xz: np.ndarray,
    pad: WipePad,
    height: float,
    offset_xy,
    force_n: float,
    erased_fraction: float,
) -> dict:
    """The figures of one wipe, the same for the operator and a policy.

    The stroke is every tick from the first to the last one at which the tool point is over
    the stroke (its x within the stroke's) and within 5 mm of where the wiper touches the pad:
    ``rms_force_error_n`` against F* and ``no_contact_fraction`` (under F*/10) are over those
    ticks. ``forces`` (N,) [N], ``tool_xz`` (N, 2) the follower's tool point [m]."""
    start = pad.stroke_start_x + float(offset_xy[0])
    touch_z = pad.top(height) + pad.wiper_below_tcp_m
    over = (tool_xz[:, 0] >= start - 0.005) & (tool_xz[:, 0] <= start + pad.stroke_length_m + 0.005)
    near = tool_xz[:, 1] <= touch_z + 0.005
    ticks = np.flatnonzero(over & near)
    window = forces[ticks[0] : ticks[-1] + 1] if ticks.size else np.zeros(1)
    return {
        "erased_fraction": round(float(erased_fraction), 4),
        "peak_force_n": round(float(forces.max()) if forces.size else 0.0, 3),
        "rms_force_error_n": round(float(np.sqrt(np.mean((window - force_n) ** 2))), 3),
        "no_contact_fraction": round(float(np.mean(window < 0.1 * force_n)), 4),
        "mean_stroke_force_n": round(float(window.mean()), 3),
        "stroke_ticks": int(window.size if ticks.size else 0),
    }


def wipe_success(metrics: dict, force_n: float, trips: int) -> bool:
    """>= 90 % of the ink erased, peak normal force <= 3 F*, no safety trip (the task's rule)."""
    return (
        metrics["erased_fraction"] >= 0.9 and metrics["peak_force_n"] <= 3 * force_n and not trips
    )


def force_height_slope(heights, mean_forces) -> float:
    """Least-squares slope of the mean stroke force against the pad height [N/cm] (ideal 0)."""
    h = np.asarray(heights, float) * 100.0
    f = np.asarray(mean_forces, float)
    if h.size < 2 or np.ptp(h) == 0:
        return float("nan")
    return float(np.polyfit(h, f, 1)[0])
