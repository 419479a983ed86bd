"""A tiny training run on the fake cell, for tests/test_kill.py: resumes from its checkpoint if it has one.

    python tests/killable_training.py RUN_DIR STEPS
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import stablegrasp.policy  # noqa: E402,F401  (first: sets OMP_WAIT_POLICY before torch loads)
import torch  # noqa: E402

from stablegrasp.config import load_config  # noqa: E402
from stablegrasp.learning.settings import TrainSettings  # noqa: E402
from stablegrasp.learning.trainer import Trainer  # noqa: E402
from stablegrasp.method import Method  # noqa: E402
from test_env import make_env  # noqa: E402

SETTINGS = {"learning.checkpoint_every": 3, "learning.phase1_steps": 6, "learning.replay_capacity": 64}


def main() -> None:
    out, steps = Path(sys.argv[1]), int(sys.argv[2])
    torch.set_num_threads(1)
    cfg = load_config("suspension").replace(**SETTINGS)
    trainer = Trainer(cfg, TrainSettings(method=Method("ours"), steps=steps, seed=3), out, make_env=lambda c, r: make_env(c, r))
    if (out / "checkpoint.pt").is_file():
        trainer.restore()
    trainer.run(progress=False)


if __name__ == "__main__":
    main()
