"""Reproduce the paper's Table I in simulation, end to end and resumable.

The paper's protocol (Task design; Dataset; Training; Table I): 20 training + 5 validation
demonstrations at object positions 0..4 (4 + 1 per position); four models, CNN+MLP and
CNN+spatial softmax, each with and without each-layer input, trained on the same data with the
same seeds; each evaluated at the 11 positions -0.5..4.5 x 5 trials with the same seeded
perturbations; the attribution matrix of each; one report.

Stages (each resumable: a killed run continues where it was when started again with the same
``--out``):

1. ``collect``: ``OUT/data/`` (kept when it already holds the protocol's 25 demonstrations);
2. ``train``: ``OUT/runs/<encoder>-<w|wo>-s<seed>/``, ``--parallel`` trainings at a time as
   ``bilateral-train`` processes (``--resume`` when a run has a ``last.pt``), each with its wall
   budget; ``done.json`` marks a finished training;
3. ``select`` (only with ``--validation-seed``): each model's seeds rolled out at the training
   positions with that perturbation seed (``bilateral-select``), ``OUT/selection/<model>/``;
   the report's section names each model's seed that validates best, with every seed's score;
4. ``eval``: one ``bilateral-eval`` table of every trained model (rows = models x seeds),
   ``OUT/success.{json,csv,md,png}``; finished rollouts are reused on resume;
5. ``ensemble`` (only with ``--ensemble``): per model with two or more finished seeds, the
   ensemble of all of them (``learning.ensemble``: the uniform mean of their commands), file
   ``OUT/ensembles/<model>-x<K>-s<seeds>.toml``, rolled out with the table's positions, trials
   and perturbations into ``OUT/ensembles/success.*``; reported as a separate recipe;
6. ``attribution``: ``OUT/attribution/<run>.{npy,png}`` over that model's evaluation rollouts;
7. ``report``: ``OUT/report.md`` (our table beside the paper's, per position; spread over seeds;
   the attribution heatmaps; loss curves; diagnostics of what fails) and ``OUT/manifest.json``
   (commit, commands, configs, dataset summary, wall time per stage, machine). The evaluated
   checkpoints are copied (weights only) to ``OUT/models/`` when each is at most 5 MB, and
   each ensemble file again there, naming those copies.

Which checkpoint is evaluated is fixed before the evaluation (``--checkpoint``, default
``last``: the paper argues that a low next-step validation loss can mean the model ignores the
image, so the best-validation checkpoint is not preferred a priori).

``--recipe NAME`` takes the protocol's settings from ``tools/research/recipes/NAME.toml`` (flags
given beside it override them); ``recon_800`` is the project's recipe (results/README.md). The
studies (the models each trains) are ``tools/research/studies/*.toml``. The code is the package
``tools.research.experiment``; this file is its command line.

    python tools/research/reproduce_table1.py --out results/table1            # CPU preset `table1`
    python tools/research/reproduce_table1.py --out runs/recipe --recipe recon_800
    python tools/research/reproduce_table1.py --out runs/paper --preset paper  # GPU sizes
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo loads: headless rendering
ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.research.experiment.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
