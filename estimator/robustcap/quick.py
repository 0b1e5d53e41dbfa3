"""`--quick` RobustCap weights made in seconds, for tests and checks while no trained weights exist:
the existing Trainer (estimator.robustcap.training) on two short simulated walks (xsens IMUs, the
MediaPipe-like detector, the default side-on scene), the tiny `RobustCapConfig.quick()` networks with
a variant's flags (config.VARIANTS). They run the whole pipeline for real; their accuracy is not the
point (the shipped weights are trained by scripts/train.py).

    model = quick_networks("robustcap")                 # cached per process
    paths = write_quick_weights(tmp_dir)                # {variant: checkpoint path}, WEIGHT_FILES names
"""

from __future__ import annotations

import functools
from pathlib import Path

import torch

from estimator.robustcap.config import VARIANTS, RobustCapConfig
from estimator.robustcap.features import windows_from_recording
from estimator.robustcap.networks import RobustCapNetworks
from estimator.robustcap.training import Trainer, save_checkpoint

QUICK_SEEDS = (1, 2)
QUICK_SECONDS = 4
QUICK_WINDOW = 60
QUICK_STRIDE = 15


@functools.lru_cache(maxsize=1)
def quick_windows() -> tuple[dict[str, torch.Tensor], ...]:
    """Windows of two 4 s procedural walks (simulated once per process)."""
    from sim.capture.session import simulate
    from sim.capture.spec import MotionSpec, SessionSpec

    recs = [simulate(SessionSpec(motion=MotionSpec(procedural=f"walk {QUICK_SECONDS} s", seed=s), imu="xsens", seed=s))
            for s in QUICK_SEEDS]
    return tuple(w for rec in recs for w in windows_from_recording(rec, QUICK_WINDOW, stride=QUICK_STRIDE))


@functools.lru_cache(maxsize=None)
def quick_networks(variant: str = "robustcap", steps: int | None = None) -> RobustCapNetworks:
    """Quick networks of `variant` (eval mode), trained from seed 0 on `quick_windows` for `steps`
    (default: the quick config's train_steps)."""
    cfg = RobustCapConfig.quick().with_variant(variant)
    windows = quick_windows()
    trainer = Trainer(cfg)
    g = torch.Generator().manual_seed(cfg.seed)

    def batches():
        while True:
            idx = torch.randperm(len(windows), generator=g)[:cfg.batch_size].tolist()
            yield torch.utils.data.default_collate([windows[i] for i in idx])

    trainer.fit(batches(), steps or cfg.train_steps, progress=False)
    return trainer.model.eval()


def write_quick_weights(folder: str | Path, variants=tuple(VARIANTS)) -> dict[str, Path]:
    """Checkpoints of the quick networks of `variants` in `folder`, under the names the estimator
    looks for (online.WEIGHT_FILES), so `ROBUSTCAP_WEIGHTS_DIR=folder` makes every variant loadable."""
    from estimator.robustcap.online import WEIGHT_FILES

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return {v: save_checkpoint(folder / WEIGHT_FILES[v], quick_networks(v), {"quick": True, "variant": v})
            for v in variants}
