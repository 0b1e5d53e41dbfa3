"""RobustCap (SIGGRAPH Asia 2023) networks, features, targets and training on simulated sessions
(FACTS.md section 1), and the online estimator with its variants. Entry points: `RobustCapConfig`,
`RobustCapNetworks`, `window_inputs`, `window_targets`, `Trainer`, `save_checkpoint` /
`load_checkpoint`, `RobustCapEstimator`.

Importing registers the estimators (estimator.registry), each a factory `(weights=None)` over
`RobustCapEstimator`: weights None loads the variant's checkpoint from `online.weights_path`
($ROBUSTCAP_WEIGHTS_DIR, else the shipped estimator/weights/), a path or RobustCapNetworks is used as is.
"""

from estimator.registry import register
from estimator.robustcap.config import RobustCapConfig
from estimator.robustcap.features import window_inputs, windows_from_recording
from estimator.robustcap.networks import RobustCapNetworks, fuse_joints
from estimator.robustcap.online import RobustCapEstimator
from estimator.robustcap.targets import window_targets
from estimator.robustcap.training import Trainer, load_checkpoint, save_checkpoint

# name -> (RobustCapEstimator flags, the weights' training variant (config.VARIANTS), tags)
ESTIMATORS: dict[str, tuple[dict, str, tuple[str, ...]]] = {
    "robustcap": ({}, "robustcap", ("robustcap", "fused")),
    "no_feedback_p1": ({"feedback_p1": False}, "robustcap", ("robustcap", "ablation")),
    "no_feedback_t3": ({"feedback_t3": False}, "robustcap", ("robustcap", "ablation")),
    "no_optimization": ({"optimization": False}, "robustcap", ("robustcap", "ablation")),
    "no_dual_coordinate": ({}, "no_dual_coordinate", ("robustcap", "ablation")),
    "imu_only": ({"mode": "imu_only"}, "robustcap", ("robustcap", "baseline", "imu")),
    "vision_only": ({"mode": "vision_only"}, "vision_only", ("robustcap", "baseline", "camera")),
}


def estimator_factory(name: str):
    """The registered factory of `name` (ESTIMATORS): `(weights=None) -> RobustCapEstimator`."""
    flags, variant, _ = ESTIMATORS[name]

    def factory(weights=None) -> RobustCapEstimator:
        return RobustCapEstimator(weights, weights_variant=variant, **flags)

    factory.__name__ = factory.__qualname__ = f"robustcap_{name}"
    factory.__doc__ = f"RobustCapEstimator{flags or ''} on the '{variant}' weights."
    return factory


for _name, (_flags, _variant, _tags) in ESTIMATORS.items():
    register(_name, estimator_factory(_name), tags=_tags)

__all__ = ["ESTIMATORS", "RobustCapConfig", "RobustCapEstimator", "RobustCapNetworks", "Trainer",
           "estimator_factory", "fuse_joints", "load_checkpoint", "save_checkpoint", "window_inputs",
           "window_targets", "windows_from_recording"]
