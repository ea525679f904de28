"""Demonstrations on the real arms (``bilateral-collect --backend dynamixel``): a person guides
the leader, the follower acts, the logger records both arms at 500 Hz.

What differs from the simulation: the episode lasts ``--seconds``; nothing tracks the object,
so its recorded pose is the nominal start pose at ``--positions`` (where the person placed it;
``object_pose_tracked`` false) and its outcome is not known (``outcome_known`` false:
bilateral-replay then compares the signals only); the frames come from ``--camera FILE`` (a
frame file, bilateral.frames) at 50 Hz, or are black without one. Each episode opens the
arms (torque on at zero current) and ends with the shutdown sequence (hold, zero current,
torque off). The controller is the ``hardware`` preset (controllers.params: the observer
subtracts a share of the modelled friction, robust to a plant with less of it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bilateral.collection_dir import collector_lock, episode_metrics, summarise
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.storage import next_index, write_episode, write_json_atomic
from robot_model import seeds
from robot_model.timing import ticks

MAX_SECONDS = 120.0


def nominal_object_pose(position: float) -> np.ndarray:
    """The object's start pose [m, quaternion w first] at grid ``position``, unperturbed."""
    from sim.scene import SceneConfig, grid_to_xy

    x, y = grid_to_xy(position)
    return np.array([x, y, SceneConfig().object_half_size[2], 1.0, 0.0, 0.0, 0.0])


def record_episode(
    arms, recorder: EpisodeRecorder, position: float, seconds: float, stop=None, camera=None
):
    """One episode on ``arms`` (opened here, shut down here), frames from ``camera``
    (:class:`bilateral.frames.SharedFrameCamera`, or None: black); the Episode, or None when
    ``stop()`` became true (the arms are shut down either way)."""
    from bilateral.dynamixel.backend import shutdown
    from controllers.params import ControllerParams

    arms.open()
    session = BilateralSession(arms=arms, params=ControllerParams.preset("hardware"))
    session.untracked_object_pose = nominal_object_pose(position)
    try:
        session.reset()
        recorder.reset()
        for _ in range(ticks(seconds)):
            if stop is not None and stop():
                return None
            if recorder.frame_due():
                if camera is not None:
                    camera.read(recorder.frame_slot())
                recorder.frame_taken(session.time)
            session.tick(recorder=recorder)
    finally:
        shutdown(session)
    metrics = episode_metrics(recorder, False, False)
    attrs = {
        "object_position": float(position),
        "object_perturbation_m": [0.0, 0.0],
        "object_pose_tracked": False,
        "outcome_known": False,
        "backend": "dynamixel",
        "camera": str(camera.path) if camera is not None else "none (black frames)",
        "backend_report": arms.report(),
        "seed": 0,
        "flow_through": "",
        "detour_probability": 0.0,
        "detour_m": 0.0,
        "detour_until_s": 0.0,
        "controller_params": session.params.to_toml(),
        "safety": {
            "counts": dict(session.controller.safety.counts),
            "events": [e.as_dict() for e in session.controller.safety.events],
        },
        "link": session.link_report(),
        **metrics,
    }
    return recorder.episode(attrs)


def collect_hardware(
    out: Path, config, positions, per_position: int, seconds: float, stop=None, camera=None
):
    """``per_position`` episodes at each of ``positions`` on the arms of ``config``."""
    from bilateral.dynamixel.backend import DynamixelArms

    with collector_lock(out):
        episode_dir = out / "episodes"
        episode_dir.mkdir(parents=True, exist_ok=True)
        recorder = EpisodeRecorder(ticks(seconds) + 1)
        first = next_index(episode_dir)
        done = 0
        for position in positions:
            for _ in range(per_position):
                print(f"episode {done + 1}: object at {position}; {seconds:.0f} s", file=sys.stderr)
                episode = record_episode(
                    DynamixelArms(config), recorder, position, seconds, stop, camera
                )
                if episode is None:
                    break
                episode.attrs["split"] = "train"
                episode.attrs["seed"] = seeds.episode_seed(0, first + done)
                write_episode(episode_dir, episode)
                done += 1
        summary = summarise(out)
        write_json_atomic(out / "summary.json", summary)
    return summary
