"""The arm interface: the simulation backend behind it drives the session exactly as before."""

import hashlib
import json

import numpy as np
import pytest

from bilateral.arms import ArmPair, SimArms
from bilateral.collect import run_demonstration
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from sim.scene import Scene
from tests.fixtures import DATA


def test_the_simulation_backend_reproduces_the_committed_run_bit_for_bit():
    ref = json.loads((DATA / "session_reference.json").read_text())
    session = BilateralSession()
    assert isinstance(session.arms, SimArms) and isinstance(session.arms, ArmPair)
    recorder = EpisodeRecorder(6000)
    run_demonstration(session, None, recorder, ref["position"], ref["seed"])
    assert recorder.n == ref["ticks"]
    for name, digest in ref["sha256"].items():
        data = np.ascontiguousarray(getattr(recorder, name)[: recorder.n])
        assert hashlib.sha256(data.tobytes()).hexdigest() == digest, name


def test_a_session_takes_a_scene_or_a_backend_not_both():
    scene = Scene()
    with pytest.raises(ValueError, match="not both"):
        BilateralSession(scene=scene, arms=SimArms(scene))
    session = BilateralSession(arms=SimArms(scene))
    assert session.scene is scene
