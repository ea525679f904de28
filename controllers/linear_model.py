"""Linear model of one joint of the bilateral pair, for analysis with python-control.

Per side (leader l, follower f), in continuous time, exactly the structure of
:mod:`controllers.hybrid` without the nonlinear model terms (gravity, friction)::

    plant:      theta  = (tau_ref' + tau_ext) / (J_a s^2)     J_a: actual joint inertia
    sampling:   tau_ref' = e^{-s T_s} tau_ref                  zero-order hold + one-tick latency
    velocity:   omega  = g s / (s + g) theta
    DOB/RFOB:   tau_dis = Q (tau_ref + g J omega) - g J omega, Q = g / (s + g);  tau_res = tau_dis
    law:        tau_ref = (J/2) Kp (theta_c - theta) + (J/2) Kd (omega_c - omega)
                          - (Kf/2) (tau_c + tau_res) + tau_dis
    link:       (theta_c, omega_c, tau_c) = the other side's response delayed by T/2 (one way)

The operator holds the leader with an impedance, tau_ext_l = Kh (theta_h - theta_l) - Bh
dtheta_l (input theta_h); the follower meets an environment tau_ext_f = -Ke theta_f - Be
dtheta_f (Ke = 0: free motion). Delays are Pade approximations. See tools/analyze_bilateral.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from robot_model.timing import CONTROL_PERIOD_S

#: Pade order of each delay block.
PADE_ORDER = 4


@dataclass(frozen=True)
class JointModel:
    """Numbers of one joint (SI units)."""

    J: float  # nominal inertia [kg m^2]
    Kp: float
    Kd: float
    Kf: float
    g: float  # rad/s
    J_actual: float  # kg m^2
    Kh: float  # operator stiffness [Nm/rad]
    Bh: float  # operator damping [Nm s/rad]
    Ts: float = CONTROL_PERIOD_S  # s


def _delay(t: float, name: str, inp: str, out: str) -> ct.StateSpace:
    if t <= 0:
        return ct.ss([], [], [], [[1.0]], inputs=inp, outputs=out, name=name)
    num, den = ct.pade(t, PADE_ORDER)
    return ct.ss(ct.tf(num, den), inputs=inp, outputs=out, name=name)


def _side(n: str, m: JointModel, other: str, one_way: float) -> list[ct.StateSpace]:
    """Blocks of side ``n`` whose command comes from side ``other``."""
    g, J = m.g, m.J
    plant = ct.ss(
        [[0.0, 1.0], [0.0, 0.0]],
        [[0.0], [1.0 / m.J_actual]],
        np.eye(2),
        [[0], [0]],
        inputs=f"{n}_u",
        outputs=[f"{n}_th", f"{n}_thd"],
        name=f"{n}_plant",
    )
    hold = _delay(m.Ts, f"{n}_hold", f"{n}_tauref", f"{n}_tauapp")
    velocity = ct.ss(
        ct.tf([g, 0.0], [1.0, g]), inputs=f"{n}_th", outputs=f"{n}_om", name=f"{n}_diff"
    )
    # tau_dis = Q (tau_ref + g J omega) - g J omega: one state x = Q (tau_ref + g J omega)
    dob = ct.ss(
        [[-g]],
        [[g, J * g * g]],
        [[1.0]],
        [[0.0, -J * g]],
        inputs=[f"{n}_tauref", f"{n}_om"],
        outputs=f"{n}_dis",
        name=f"{n}_dob",
    )
    kp, kd, kf = 0.5 * J * m.Kp, 0.5 * J * m.Kd, 0.5 * m.Kf
    law = ct.ss(
        [],
        [],
        [],
        [[kp, -kp, kd, -kd, -kf, 1.0 - kf]],
        inputs=[f"{n}_thc", f"{n}_th", f"{n}_omc", f"{n}_om", f"{n}_tauc", f"{n}_dis"],
        outputs=f"{n}_tauref",
        name=f"{n}_law",
    )
    links = [
        _delay(one_way, f"{n}_link_{k}", f"{other}_{src}", f"{n}_{dst}")
        for k, (src, dst) in enumerate((("th", "thc"), ("om", "omc"), ("dis", "tauc")))
    ]
    inject = ct.summing_junction([f"{n}_tauapp", f"{n}_text"], f"{n}_u", name=f"{n}_sum")
    return [plant, hold, velocity, dob, law, inject, *links]


def bilateral_pair(
    m: JointModel, round_trip_delay: float = 0.0, Ke: float = 0.0, Be: float = 0.0
) -> ct.LinearICSystem:
    """Closed loop from the hand's reference theta_h to the pair's signals.

    Outputs: l_th, f_th, l_text (operator torque on the leader), f_text (environment torque on
    the follower), l_dis, f_dis (= tau_res).
    """
    one_way = 0.5 * round_trip_delay
    blocks = _side("l", m, "f", one_way) + _side("f", m, "l", one_way)
    operator = ct.ss(
        [],
        [],
        [],
        [[m.Kh, -m.Kh, -m.Bh]],
        inputs=["th_h", "l_th", "l_thd"],
        outputs="l_text",
        name="operator",
    )
    environment = ct.ss(
        [], [], [], [[-Ke, -Be]], inputs=["f_th", "f_thd"], outputs="f_text", name="environment"
    )
    outputs = ["l_th", "f_th", "l_text", "f_text", "l_dis", "f_dis"]
    return ct.interconnect(
        [*blocks, operator, environment],
        inplist=["th_h"],
        outlist=outputs,
        inputs=["th_h"],
        outputs=outputs,
        check_unused=False,
    )


def is_stable(sys: ct.LinearICSystem, tol: float = 1e-9) -> bool:
    return bool(np.all(np.real(sys.poles()) < -tol))


def loop_at_follower(m: JointModel, Ke: float = 0.0, Be: float = 0.0) -> ct.StateSpace:
    """Open loop broken at the follower's torque reference (negative-feedback convention)."""
    blocks = _side("l", m, "f", 0.0) + _side("f", m, "l", 0.0)
    for k, b in enumerate(blocks):  # cut: the follower's hold takes an external input
        if b.name == "f_hold":
            blocks[k] = _delay(m.Ts, "f_hold", "f_break", "f_tauapp")
    operator = ct.ss(
        [], [], [], [[-m.Kh, -m.Bh]], inputs=["l_th", "l_thd"], outputs="l_text", name="operator"
    )
    environment = ct.ss(
        [], [], [], [[-Ke, -Be]], inputs=["f_th", "f_thd"], outputs="f_text", name="environment"
    )
    sys = ct.interconnect(
        [*blocks, operator, environment],
        inplist=["f_break"],
        outlist=["f_tauref"],
        check_unused=False,
    )
    return -sys


def delay_margin(
    m: JointModel, Ke: float = 0.0, Be: float = 0.0, t_max: float = 0.2, resolution: float = 1e-4
) -> float:
    """Largest round-trip delay [s] that keeps the pair stable (bisection; Pade delays)."""
    if not is_stable(bilateral_pair(m, 0.0, Ke, Be)):
        return 0.0
    if is_stable(bilateral_pair(m, t_max, Ke, Be)):
        return t_max
    lo, hi = 0.0, t_max
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if is_stable(bilateral_pair(m, mid, Ke, Be)):
            lo = mid
        else:
            hi = mid
    return lo


def frequency_response(sys: ct.LinearICSystem, output: str, omega: np.ndarray) -> np.ndarray:
    """Complex response from th_h to ``output`` at ``omega`` [rad/s]."""
    index = sys.output_labels.index(output)
    resp = ct.frequency_response(sys[index, 0], omega)
    return np.asarray(resp.complex).reshape(-1)


def analyse_joint(m: JointModel, Ke: float, Be: float, omega: np.ndarray) -> dict:
    """Poles, stability, loop margins, delay margins and the two Bode curves of one joint."""
    free = bilateral_pair(m)
    contact = bilateral_pair(m, 0.0, Ke, Be)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(loop_at_follower(m))
    position = frequency_response(free, "f_th", omega) / frequency_response(free, "l_th", omega)
    force = -frequency_response(contact, "f_text", omega) / frequency_response(
        contact, "l_text", omega
    )
    poles = free.poles()
    return {
        "poles_free": [[float(p.real), float(p.imag)] for p in poles],
        "slowest_pole_free": float(np.max(poles.real)),
        "stable_free": is_stable(free),
        "stable_contact": is_stable(contact),
        "stable_contact_undamped": is_stable(bilateral_pair(m, 0.0, Ke, 0.0)),
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else None,
        "phase_margin_deg": float(pm) if np.isfinite(pm) else None,
        "gain_crossover_rad_s": float(wgc) if np.isfinite(wgc) else None,
        "phase_crossover_rad_s": float(wpc) if np.isfinite(wpc) else None,
        "delay_margin_free_s": delay_margin(m),
        "delay_margin_contact_s": delay_margin(m, Ke, Be),
        "position_stiffness_Nm_per_rad": 0.5 * m.J * m.Kp,
        "_bode_position": position,
        "_bode_force": force,
    }
