"""Run the stages of a pre-registered results folder (``results/NAME``): train, snapshot,
average, eval, validate, logs. The code is ``tools.research.experiment.folder``; this file is
its command line (``--help``)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.research.experiment.folder import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
