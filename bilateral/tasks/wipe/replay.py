"""``bilateral-replay`` of a wipe: the pad at the episode's recorded height and place, the
object parked as recorded, the ink tracked as the operator's wipe tracked it; the outcome is
the wipe's success (>= 90 % of the ink erased, peak force <= 3 F*: sim.wipe.wipe_success)."""

from __future__ import annotations

import numpy as np

from bilateral.storage import EpisodeError
from bilateral.tasks import ReplayWorld


def replay_world(ep, path) -> ReplayWorld:
    import mujoco

    from sim.scene import Scene, SceneConfig
    from sim.wipe import InkTracker, WipePad, set_pad_height, stroke_metrics, wipe_success

    attrs = ep.attrs
    try:
        height = float(attrs["pad_height_m"])
        offset = np.asarray(attrs["pad_offset_m"], dtype=float).reshape(2)
        force_n = float(attrs["target_force_n"])
        recorded = {"wiped": bool(attrs["wipe"]["success"])}
    except (KeyError, TypeError, ValueError) as exc:
        raise EpisodeError(
            path, "pad_height_m", f"a wipe episode's attributes are missing or malformed ({exc})"
        ) from None
    pad = WipePad()
    scene = Scene(SceneConfig(wipe_pad=pad))
    set_pad_height(scene, pad, height, offset)
    scene.reset(2.0, ep.theta[0, 0], ep.theta[0, 1])
    scene.object_qpos[:] = ep.object_pose[0]
    mujoco.mj_forward(scene.model, scene.data)
    ink = InkTracker(scene, pad, 0.5 * force_n, offset)
    tool: list[tuple[float, float]] = []

    def after_write(_k: int) -> None:
        ink.update()
        tcp = scene.tcp_position(1)
        tool.append((tcp[0], tcp[2]))

    def outcome() -> dict:
        metrics = stroke_metrics(np.array(ink.forces), np.array(tool), pad, height, offset,
                                 force_n, ink.erased_fraction())  # fmt: skip
        return {"wiped": bool(wipe_success(metrics, force_n, 0))}

    return ReplayWorld(scene, recorded, outcome, after_write)
