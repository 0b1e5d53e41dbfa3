#!/usr/bin/env python
"""How the optimisation's translation prior (estimator.robustcap.optimize.W_TRANSLATION) trades the
keypoints' pull against the filter's and T3's: run built-in scenarios with RobustCap at several
translation weights, with and without the T3 feedback, and print TE and jitter per camera phase.

    python scripts/study_translation_prior.py                    # out_of_view_reentry, occlusion_walk, fast_motion; 0 3 10
    python scripts/study_translation_prior.py occlusion_walk --weights 0 3 30

Shipped weights, each scenario's pinned seed, one torch thread. The table in docs/ESTIMATORS.md
("Optimisation") was made with the defaults.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenarios", nargs="*", default=["out_of_view_reentry", "occlusion_walk", "fast_motion"])
    p.add_argument("--weights", nargs="+", type=float, default=[0.0, 3.0, 10.0],
                   help="translation weights (per m^2 of increment) to try")
    args = p.parse_args(argv)

    import numpy as np
    import torch

    import estimator as api
    from estimator.robustcap.online import RobustCapEstimator
    from estimator.robustcap.optimize import PoseOptimizer
    from scenarios.metrics import camera_truth, frame_errors, imu_phases, phase_masks
    from scenarios.registry import get
    from sim.capture.session import simulate_spec

    torch.set_num_threads(1)
    for name in args.scenarios:
        recording = simulate_spec(get(name).session)
        truth = camera_truth(recording)
        masks = phase_masks(truth.time_s, imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase))
        print(f"## {name}")
        for weight in args.weights:
            for feedback_t3 in (True, False):
                est = RobustCapEstimator(feedback_t3=feedback_t3)
                est.optimizer = PoseOptimizer(est.skeleton, translation_weight=weight)
                errors = frame_errors(api.run_estimator(est, recording), truth).values
                cells = []
                for metric in ("te_cm", "jitter_mps3"):
                    v = errors[metric]
                    cells += [f"{metric}@{ph} {np.nanmean(v[m]):.1f}" for ph, m in masks.items()
                              if m.any() and np.isfinite(v[m]).any()]
                print(f"W_TRANSLATION {weight:g} feedback_t3 {feedback_t3}: " + ", ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
