"""The two-arm scene: leader in free space, follower at a table with one graspable object.

World frame: z up, the table top at z = 0, the follower's base at the origin facing +x. The object
row runs along y: grid position p (the paper's -0.5 ... 4.5) puts the object's centre at
``x = GRID_X``, ``y = (p - GRID_CENTER) * GRID_SPACING`` (3 cm per unit, so the 11 positions span
15 cm). The place target is a disc of radius ``target_radius`` centred at ``TARGET_XY``, closer to
the robot ("the centre of the workspace"). The leader stands 1 m behind the follower, touches
nothing, and its geoms are in visual group 3 so the policy camera never sees it.

One control tick is one 2 ms physics step (500 Hz). Joint angles are read like the real encoders:
quantised to 2 pi / 4096 rad. True angles and velocities are not for controllers (they estimate
their own): tests read them, and so does the simulated operator, standing for a person who sees
and feels the leader directly.

By default the plant is the controller's model: MuJoCo and Pinocchio are built from the same
numbers (robot_model.spec) and the torque acts in the step it is computed. :class:`PlantMismatch`
makes them differ: seeded per-link mass and inertia errors, scaled joint friction, a delay of
whole ticks between the torque reference and the motor, and torque noise, for testing how the
observers and the bilateral law hold up (README: plant mismatch).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

from robot_model import mjcf, seeds, spec
from robot_model.timing import CONTROL_PERIOD_S

#: The paper's 11 object positions (Task design): trained at 0..4, evaluated at all.
GRID_POSITIONS: tuple[float, ...] = tuple(np.arange(-0.5, 4.51, 0.5).round(1).tolist())
GRID_SPACING = 0.03  # m per grid unit
GRID_CENTER = 2.0  # grid position at y = 0
GRID_X = 0.30  # m, object row distance from the follower base
TARGET_XY = (0.20, 0.0)  # m, the place target ("centre of the workspace")
LEADER_BASE = (-1.0, 0.0, 0.0)
CONTROL_PERIOD = CONTROL_PERIOD_S  # s, 500 Hz (robot_model.timing)
LIFT_HEIGHT = 0.02  # m, the paper's success criterion: the object rises off the table


_CONTACT_TYPES = (
    mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS,
    mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL,
    mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC,
)


class PositionError(ValueError):
    """An object position outside the paper's grid range, or not a number."""


def grid_to_xy(position: float) -> tuple[float, float]:
    """World (x, y) of the object's centre at grid ``position`` [m]."""
    p = float(position)
    if not math.isfinite(p) or p < GRID_POSITIONS[0] - 1e-9 or p > GRID_POSITIONS[-1] + 1e-9:
        raise PositionError(
            f"object position {position!r} is outside the grid range "
            f"[{GRID_POSITIONS[0]}, {GRID_POSITIONS[-1]}]"
        )
    return GRID_X, (p - GRID_CENTER) * GRID_SPACING


def placement_offset(perturbation_seed: int | None, perturbation_mm: float = 3.0) -> np.ndarray:
    """The seeded (dx, dy) [m] that :meth:`Scene.reset` adds to the object's grid place, each
    uniform within +-``perturbation_mm``; zeros without a seed."""
    if perturbation_seed is None:
        return np.zeros(2)
    rng = np.random.default_rng(perturbation_seed)
    return rng.uniform(-1.0, 1.0, size=2) * perturbation_mm * 1e-3


def object_xy(
    position: float, perturbation_seed: int | None = None, perturbation_mm: float = 3.0
) -> tuple[float, float]:
    """World (x, y) [m] where :meth:`Scene.reset` puts the object's centre: grid ``position``
    plus :func:`placement_offset`. An evaluation rollout's seed is its perturbation seed."""
    x, y = grid_to_xy(position)
    offset = placement_offset(perturbation_seed, perturbation_mm)
    return float(x + offset[0]), float(y + offset[1])


@dataclass
class PlantMismatch:
    """How the simulated arms differ from the controller's nominal model (both arms alike).

    ``mass_spread``: each link's mass and inertia scaled by a seeded factor drawn uniformly in
    [1 - spread, 1 + spread]; ``friction_scale``: the joints' Coulomb friction and viscous
    damping times this; ``actuation_delay_ticks``: the torque reference reaches the motors this
    many 2 ms ticks later; ``torque_noise_nm``: Gaussian noise (std, Nm) on every motor torque.
    """

    mass_spread: float = 0.0
    friction_scale: float = 1.0
    actuation_delay_ticks: int = 0
    torque_noise_nm: float = 0.0
    seed: int = 0

    def validate(self) -> None:
        if not 0.0 <= self.mass_spread < 1.0:
            raise ValueError(f"mass_spread must be in [0, 1), got {self.mass_spread}")
        if self.friction_scale < 0 or self.torque_noise_nm < 0:
            raise ValueError("friction_scale and torque_noise_nm must be >= 0")
        if self.actuation_delay_ticks < 0:
            raise ValueError("actuation_delay_ticks must be >= 0")

    @property
    def exact(self) -> bool:
        return self == PlantMismatch(seed=self.seed)


#: The stated mismatch of the robustness tests and the README figures.
STATED_MISMATCH = PlantMismatch(
    mass_spread=0.2, friction_scale=1.5, actuation_delay_ticks=1, torque_noise_nm=0.01, seed=1
)


@dataclass
class SceneConfig:
    """Scene geometry and physical constants (SI units)."""

    object_half_size: tuple[float, float, float] = (0.02, 0.02, 0.025)  # m, a 4x4x5 cm box
    object_mass: float = 0.05  # kg
    object_friction: float = 1.0
    target_radius: float = 0.04  # m
    perturbation_mm: float = 3.0  # max |dx|, |dy| of the seeded placement perturbation
    #: Optional rigid block (centre, half sizes) the follower's hand can press against.
    obstacle: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    camera_pos: tuple[float, float, float] = (0.72, -0.36, 0.5)
    camera_target: tuple[float, float, float] = (0.24, 0.0, 0.0)
    camera_fovy: float = 42.0  # deg, about the RealSense D435i colour camera
    #: The plant against the controller's model (default: exactly the model).
    mismatch: PlantMismatch = field(default_factory=PlantMismatch)
    #: Optional pad to wipe (sim.wipe.WipePad): the force-relevant task; its height is set
    #: per episode with sim.wipe.set_pad_height.
    wipe_pad: object | None = None


def _look_at(pos, target) -> str:
    forward = np.asarray(target, float) - np.asarray(pos, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return mjcf._fmt(np.concatenate([right, up]))


def _add_wipe_pad(world: ET.Element, pad) -> None:
    """The pad (sim.wipe.WipePad) on a mocap body, whose height changes per episode (a moved
    world geom would keep its compiled bounding volume, and the collision mid-phase would miss
    it). ``model = "spring"``: the pad's top is a light block on a vertical slide joint with a
    real spring and damper (N/m, N s/m), gravity-compensated, so the stiffness the wiper meets
    is the one asked for; MuJoCo's contact between wiper and block is stiff in series with it.
    ``model = "contact"``: the block is fixed and its softness is MuJoCo's contact parameters
    (solref -K -D), whose stiffness is an acceleration per metre scaled by the contact's
    effective mass and impedance, not N/m (it measured about 1.5e5 N/m against the wiper)."""
    pad.validate()
    pad_body = ET.SubElement(
        world,
        "body",
        name="wipe_pad_body",
        mocap="true",
        pos=mjcf._fmt((*pad.center_xy, pad.nominal_top_m - pad.half_thickness_m)),
    )
    attrs = {}
    parent = pad_body
    if pad.model == "spring":
        parent = ET.SubElement(pad_body, "body", name="wipe_pad_top", gravcomp="1")
        ET.SubElement(
            parent,
            "joint",
            name="wipe_pad_slide",
            type="slide",
            axis="0 0 1",
            stiffness=repr(float(pad.stiffness_n_per_m)),
            damping=repr(float(pad.damping())),
            range=f"{-pad.travel_m!r} 0",
        )
        attrs["mass"] = repr(pad.moving_mass_kg)
    elif pad.stiffness_n_per_m is not None:
        attrs["solref"] = f"{-pad.stiffness_n_per_m} {-pad.damping()}"
    ET.SubElement(
        parent,
        "geom",
        name="wipe_pad",
        type="box",
        size=mjcf._fmt((*pad.half_xy, pad.half_thickness_m)),
        rgba="0.92 0.92 0.88 1",
        contype="0",
        conaffinity="2",
        friction="0.4 0.005 0.0001",
        **attrs,
    )


def scene_mjcf(config: SceneConfig | None = None) -> str:
    """MJCF text of the full scene."""
    cfg = config or SceneConfig()
    root = ET.Element("mujoco", model="crane_x7_bilateral")
    mjcf.header(root)
    ET.SubElement(root, "statistic", center="0.2 0 0.2", extent="0.8")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="top", pos="0.3 0 1.5", dir="0 0 -1", diffuse="0.8 0.8 0.8")
    ET.SubElement(
        world, "light", name="side", pos="1.0 -0.6 1.0", dir="-0.6 0.4 -0.6", diffuse="0.4 0.4 0.4"
    )
    # A plain floor for the side view: a textured one costs ~25 % more per 64x64 frame.
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        size="3 3 0.1",
        pos="0 0 -0.72",
        rgba="0.5 0.5 0.53 1",
        contype="0",
        conaffinity="0",
    )
    # Table: conaffinity 1|2 so both the object (contype 1) and the hand (contype 2) rest on it.
    ET.SubElement(
        world,
        "geom",
        name="table",
        type="box",
        size="0.45 0.45 0.36",
        pos="0.25 0 -0.36",
        rgba="0.62 0.5 0.38 1",
        contype="0",
        conaffinity="3",
        friction="0.8 0.005 0.0001",
    )
    ET.SubElement(
        world,
        "geom",
        name="target",
        type="cylinder",
        size=f"{cfg.target_radius} 0.0005",
        pos=f"{TARGET_XY[0]} {TARGET_XY[1]} 0.0005",
        rgba="0.2 0.6 0.3 1",
        contype="0",
        conaffinity="0",
    )
    if cfg.obstacle is not None:
        centre, half = cfg.obstacle
        ET.SubElement(
            world,
            "geom",
            name="obstacle",
            type="box",
            size=mjcf._fmt(half),
            pos=mjcf._fmt(centre),
            rgba="0.3 0.3 0.7 1",
            contype="0",
            conaffinity="2",
        )
    if cfg.wipe_pad is not None:
        _add_wipe_pad(world, cfg.wipe_pad)
    ET.SubElement(
        world,
        "camera",
        name="policy",
        pos=mjcf._fmt(cfg.camera_pos),
        xyaxes=_look_at(cfg.camera_pos, cfg.camera_target),
        fovy=repr(cfg.camera_fovy),
    )
    ET.SubElement(
        world,
        "camera",
        name="side",
        pos="0.1 -1.6 0.75",
        xyaxes=_look_at((0.1, -1.6, 0.75), (-0.4, 0.0, 0.15)),
        fovy="50",
    )
    # Pedestal for the leader (visual only).
    ET.SubElement(
        world,
        "geom",
        name="leader_pedestal",
        type="box",
        size="0.1 0.1 0.36",
        pos=f"{LEADER_BASE[0]} {LEADER_BASE[1]} -0.36",
        rgba="0.4 0.4 0.45 1",
        contype="0",
        conaffinity="0",
        group="3",
    )
    world.append(mjcf.arm_body("leader_", LEADER_BASE, collide=False, rgba="0.75 0.8 0.95 1"))
    follower = mjcf.arm_body("follower_", (0.0, 0.0, 0.0), collide=True)
    if cfg.wipe_pad is not None:  # the wiper the follower holds: a block below the fingers
        gripper = follower.find(".//body[@name='follower_gripper_base']")
        radius = cfg.wipe_pad.wiper_radius_m
        ET.SubElement(
            gripper,
            "geom",
            name="follower_wiper",
            type="sphere",
            size=repr(radius),
            pos=mjcf._fmt((0.0, 0.0, spec.TCP_OFFSET[2] + cfg.wipe_pad.wiper_below_tcp_m - radius)),
            mass=repr(cfg.wipe_pad.wiper_mass_kg),
            rgba="0.2 0.35 0.8 1",
            contype="2",
            conaffinity="0",
            friction="0.4 0.005 0.0001",
        )
    world.append(follower)
    obj = ET.SubElement(world, "body", name="object", pos=f"{GRID_X} 0 {cfg.object_half_size[2]}")
    ET.SubElement(obj, "freejoint", name="object_joint")
    ET.SubElement(
        obj,
        "geom",
        name="object_geom",
        type="box",
        size=mjcf._fmt(cfg.object_half_size),
        mass=repr(cfg.object_mass),
        rgba="0.85 0.15 0.1 1",
        contype="1",
        conaffinity="3",
        condim="4",
        friction=f"{cfg.object_friction} 0.02 0.001",
    )
    actuator = ET.SubElement(root, "actuator")
    actuator.extend(mjcf.arm_actuators("leader_") + mjcf.arm_actuators("follower_"))
    equality = ET.SubElement(root, "equality")
    equality.extend(mjcf.arm_equalities("leader_") + mjcf.arm_equalities("follower_"))
    return mjcf.to_string(root)


class _Arm:
    """Index bookkeeping for one arm inside the scene model."""

    def __init__(self, model: mujoco.MjModel, prefix: str) -> None:
        names = [prefix + n for n in spec.JOINT_NAMES]
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        self.qpos = np.array([model.jnt_qposadr[i] for i in ids])
        self.dof = np.array([model.jnt_dofadr[i] for i in ids])
        mimic = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + spec.MIMIC_FINGER.name)
        self.mimic_qpos = int(model.jnt_qposadr[mimic])
        self.mimic_dof = int(model.jnt_dofadr[mimic])
        self.tcp_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + "tcp")
        self.base_pos = model.body(prefix + "mount").pos.copy()


class Scene:
    """Both arms and the object; one :meth:`step` is one 2 ms control tick.

    Arm arrays are (2, 8): row 0 the leader, row 1 the follower, columns the paper's joints 0-7.
    """

    LEADER, FOLLOWER = 0, 1

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = config or SceneConfig()
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(self.config))
        self.data = mujoco.MjData(self.model)
        self.arms = (_Arm(self.model, "leader_"), _Arm(self.model, "follower_"))
        self._qpos_idx = np.stack([a.qpos for a in self.arms])
        self._dof_idx = np.stack([a.dof for a in self.arms])
        self._ctrl = self.data.ctrl.reshape(2, spec.N_JOINTS)  # view: leader motors, then follower
        obj_joint = self.model.joint("object_joint")
        self._obj_qpos = int(obj_joint.qposadr[0])
        self._obj_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "object_geom")
        self._hand_geoms = {
            i
            for i in range(self.model.ngeom)
            if self.model.geom_contype[i] == 2
            and self.model.body(self.model.geom_bodyid[i]).name.startswith("follower_")
        }
        self._apply_mismatch(self.config.mismatch)
        self._half = np.array(self.config.object_half_size)
        self._corners = (
            np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            * self._half
        )
        self.object_position: float = GRID_CENTER
        self.object_offset = np.zeros(2)
        self.reset()

    def _apply_mismatch(self, m: PlantMismatch) -> None:
        m.validate()
        self._delay: deque | None = None
        noise_seed = seeds.mismatch_noise_seed(m.seed)
        self._noise_rng = np.random.default_rng(noise_seed) if m.torque_noise_nm else None
        if m.exact:
            return
        rng = seeds.stream(m.seed)
        model = self.model
        for prefix in ("leader_", "follower_"):
            bodies = [
                b
                for b in range(model.nbody)
                if model.body(b).name.startswith(prefix) and model.body_mass[b] > 0
            ]
            scale = rng.uniform(1.0 - m.mass_spread, 1.0 + m.mass_spread, len(bodies))
            model.body_mass[bodies] *= scale
            model.body_inertia[bodies] *= scale[:, None]
        arm_dofs = np.concatenate([self._dof_idx.ravel(), [a.mimic_dof for a in self.arms]])
        model.dof_frictionloss[arm_dofs] *= m.friction_scale
        model.dof_damping[arm_dofs] *= m.friction_scale
        if m.actuation_delay_ticks:
            self._delay = deque(
                [np.zeros((2, spec.N_JOINTS)) for _ in range(m.actuation_delay_ticks)],
                maxlen=m.actuation_delay_ticks,
            )

    # ----------------------------------------------------------------------------------- set-up
    def reset(
        self,
        position: float = GRID_CENTER,
        q_leader: np.ndarray | None = None,
        q_follower: np.ndarray | None = None,
        perturbation_seed: int | None = None,
    ) -> None:
        """Start a new episode: arms at rest at the given angles (default SRDF ``home``), object
        at grid ``position`` with an optional seeded perturbation of up to ``perturbation_mm``."""
        x, y = grid_to_xy(position)
        offset = placement_offset(perturbation_seed, self.config.perturbation_mm)
        mujoco.mj_resetData(self.model, self.data)
        if self._delay is not None:
            for queued in self._delay:
                queued[:] = 0.0  # no torque of the last episode is still on its way
        for arm, q in zip(self.arms, (q_leader, q_follower), strict=True):
            angles = spec.HOME_POSE if q is None else np.asarray(q, float)
            self.data.qpos[arm.qpos] = angles
            self.data.qpos[arm.mimic_qpos] = angles[spec.GRIPPER]
        adr = self._obj_qpos
        self.data.qpos[adr : adr + 3] = (x + offset[0], y + offset[1], self._half[2])
        self.data.qpos[adr + 3 : adr + 7] = (1.0, 0.0, 0.0, 0.0)
        self.object_position = float(position)
        self.object_offset = offset
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------------------ the tick
    def step(
        self,
        torque: np.ndarray,
        operator_torque: np.ndarray | None = None,
        follower_external: np.ndarray | None = None,
    ) -> None:
        """Advance one 2 ms tick.

        ``torque`` (2, 8): motor torque references [Nm] (MuJoCo clips at the servo limit).
        ``operator_torque`` (8,): the operator's hand on the leader, as joint torque [Nm].
        ``follower_external`` (8,): a known external joint torque on the follower (tests) [Nm].
        """
        if self._delay is not None:  # the motors get the reference of delay ticks ago
            oldest = self._delay[0]
            self._ctrl[:] = oldest
            oldest[:] = torque
            self._delay.rotate(-1)
        else:
            self._ctrl[:] = torque
        if self._noise_rng is not None:
            self._ctrl += self._noise_rng.normal(
                0.0, self.config.mismatch.torque_noise_nm, (2, spec.N_JOINTS)
            )
        applied = self.data.qfrc_applied
        if operator_torque is not None:
            applied[self._dof_idx[0]] = operator_torque
        if follower_external is not None:
            applied[self._dof_idx[1]] = follower_external
        mujoco.mj_step(self.model, self.data)

    def measured_angles(self) -> np.ndarray:
        """(2, 8) joint angles as the encoders report them (2 pi / 4096 resolution) [rad]."""
        q = self.data.qpos[self._qpos_idx]
        return np.round(q * (1.0 / spec.ENCODER_RESOLUTION)) * spec.ENCODER_RESOLUTION

    def true_angles(self) -> np.ndarray:
        """(2, 8) exact joint angles [rad] (tests only)."""
        return self.data.qpos[self._qpos_idx]

    def true_velocities(self) -> np.ndarray:
        """(2, 8) exact joint velocities [rad/s] (tests only)."""
        return self.data.qvel[self._dof_idx]

    def applied_torque(self) -> np.ndarray:
        """(2, 8) motor torques actually applied after the servo clip [Nm]."""
        return self.data.actuator_force.reshape(2, spec.N_JOINTS).copy()

    @property
    def time(self) -> float:
        return float(self.data.time)

    # ------------------------------------------------------------------------- the object
    def object_pose(self) -> np.ndarray:
        """Object centre position (3) and orientation quaternion (4, w first)."""
        adr = self._obj_qpos
        return self.data.qpos[adr : adr + 7].copy()

    @property
    def object_qpos(self) -> np.ndarray:
        """View of the object's pose in qpos (position, quaternion w first); writable (call
        mj_forward after writing); do not keep it across ticks."""
        return self.data.qpos[self._obj_qpos : self._obj_qpos + 7]

    def object_lowest_z(self) -> float:
        """Height of the object's lowest corner above the table top [m]."""
        rot = self.data.xmat[self.model.geom_bodyid[self._obj_geom]].reshape(3, 3)
        centre = self.data.qpos[self._obj_qpos : self._obj_qpos + 3]
        return float(np.min(centre[2] + self._corners @ rot[2]))

    def lifted(self) -> bool:
        """The paper's success: the object's lowest point is >= 2 cm above the table."""
        return self.object_lowest_z() >= LIFT_HEIGHT

    def object_in_hand_contact(self) -> bool:
        """Whether any follower hand geom touches the object."""
        for k in range(self.data.ncon):
            c = self.data.contact[k]
            pair = {int(c.geom1), int(c.geom2)}
            if self._obj_geom in pair and pair & self._hand_geoms:
                return True
        return False

    def placed(self) -> bool:
        """The object rests on the table inside the target disc and the hand has let go."""
        centre = self.data.qpos[self._obj_qpos : self._obj_qpos + 3]
        dist = math.hypot(centre[0] - TARGET_XY[0], centre[1] - TARGET_XY[1])
        resting = self.object_lowest_z() < 0.005
        return bool(
            dist <= self.config.target_radius and resting and not self.object_in_hand_contact()
        )

    def contact_joint_torque(self) -> np.ndarray:
        """(2, 8) joint torque that contacts exert on each arm [Nm] (exact; tests only).

        Sum of J^T f over the contact constraint rows; the mimic finger's share goes to the
        gripper coordinate.
        """
        d = self.data
        rows = np.isin(d.efc_type, _CONTACT_TYPES)
        out = np.zeros((2, spec.N_JOINTS))
        if not rows.any():
            return out
        jac = d.efc_J.reshape(d.nefc, self.model.nv)[rows]
        qfrc = jac.T @ d.efc_force[rows]
        for k, arm in enumerate(self.arms):
            out[k] = qfrc[arm.dof]
            out[k, spec.GRIPPER] += qfrc[arm.mimic_dof]
        return out

    def tcp_position(self, arm: int) -> np.ndarray:
        """World position of an arm's tool centre point [m]."""
        return self.data.site_xpos[self.arms[arm].tcp_site].copy()
