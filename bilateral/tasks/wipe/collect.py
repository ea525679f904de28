"""Demonstrations of the force task: the operator wipes the pad at each height, through the
leader, while the logger records both arms at 500 Hz and the camera at 50 Hz
(``bilateral-collect --task wipe``). One HDF5 file per episode, the format of every other
collection (bilateral.storage); the attrs name the task, the pad's height and placement, F*
and the wipe's figures."""

from __future__ import annotations

from pathlib import Path

from bilateral.collection_dir import collector_lock, episode_metrics
from bilateral.recorder import EpisodeRecorder
from bilateral.session import BilateralSession
from bilateral.storage import next_index, write_episode, write_json_atomic
from bilateral.tasks.wipe.operator import demo_force, run_wipe
from robot_model import seeds
from robot_model.timing import ticks


def collect_wipe(
    out: Path,
    heights,
    per_height: int,
    val_per_height: int,
    seed: int = 0,
    progress: bool = True,
    pad=None,
    stop=None,
    timing=None,
) -> dict:
    """Append ``per_height`` demonstrations at each of ``heights`` [m] to ``out`` (the last
    ``val_per_height`` of each are validation); summary.json: the operator's figures.
    ``stop()`` true ends it after the episode in progress (every written one is whole);
    ``timing`` is the operator's (bilateral.tasks.wipe.operator.WipeTiming, default its own)."""
    from dataclasses import asdict

    from tqdm import tqdm

    from bilateral.tasks.wipe.operator import WipeTiming
    from sim.render import AsyncCamera
    from sim.scene import Scene, SceneConfig
    from sim.wipe import WipePad, check_height, pad_offset

    pad = pad or WipePad()
    timing = timing or WipeTiming()
    timing.validate()
    for h in heights:
        check_height(h)
    with collector_lock(out):
        episode_dir = out / "episodes"
        session = BilateralSession(scene=Scene(SceneConfig(wipe_pad=pad)))
        camera = AsyncCamera(session.scene.model, "policy", 64)
        recorder = EpisodeRecorder(ticks(20.0))
        first = next_index(episode_dir) if episode_dir.is_dir() else 0
        jobs = [(h, "val" if k >= per_height - val_per_height else "train")
                for h in heights for k in range(per_height)]  # fmt: skip
        rows = []
        for i, (height, split) in enumerate(tqdm(jobs, desc="wipe demos", disable=not progress)):
            if stop is not None and stop():
                break
            episode_seed = seeds.episode_seed(seed, first + i)
            force = demo_force(episode_seed)
            result = run_wipe(session, pad, height, force, episode_seed, recorder, camera=camera,
                              timing=timing)  # fmt: skip
            attrs = {
                "task": "wipe",
                "pad_height_m": float(height),
                "pad_offset_m": pad_offset(pad, episode_seed).tolist(),
                "target_force_n": force,
                "object_position": 2.0,
                "split": split,
                "seed": int(episode_seed),
                "flow_through": "",
                "detour_probability": 0.0,
                "controller_params": session.params.to_toml(),
                "safety": {
                    "counts": dict(session.controller.safety.counts),
                    "events": [e.as_dict() for e in session.controller.safety.events],
                },
                "wipe": result.as_dict(force),
                "wipe_timing": asdict(timing),
                **episode_metrics(recorder, False, False),
            }
            path = write_episode(episode_dir, recorder.episode(attrs))
            rows.append({"file": f"episodes/{path.name}", "height_m": height, "split": split,
                         "target_force_n": round(force, 3), **result.as_dict(force)})  # fmt: skip
        camera.close()
        by_height = {}
        for row in rows:
            cell = by_height.setdefault(str(row["height_m"]), {"episodes": 0, "success": 0})
            cell["episodes"] += 1
            cell["success"] += int(row["success"])
        summary = {"task": "wipe", "episodes": rows, "by_height": by_height}
        write_json_atomic(out / "summary.json", summary)
    return summary


def collect_heights_cm(
    out: Path, heights_cm, per_height: int, val_per_height: int, seed: int = 0,
    progress: bool = True, stop=None, rest_s: float | None = None,
    park_rise_cm: float | None = None,
) -> dict:  # fmt: skip
    """:func:`collect_wipe` with the heights in cm (the ``--task wipe`` grid of the command
    lines); ``rest_s`` and ``park_rise_cm`` replace the operator's (WipeTiming) when given."""
    from dataclasses import replace

    from bilateral.tasks.wipe.operator import WipeTiming

    timing = WipeTiming()
    if rest_s is not None:
        timing = replace(timing, rest_s=float(rest_s))
    if park_rise_cm is not None:
        timing = replace(timing, park_rise_m=round(float(park_rise_cm) / 100.0, 6))
    heights = tuple(round(h / 100.0, 6) for h in heights_cm)
    return collect_wipe(out, heights, per_height, val_per_height, seed, progress, stop=stop,
                        timing=timing)  # fmt: skip
