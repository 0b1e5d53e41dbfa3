"""RobustCap (SIGGRAPH Asia 2023) networks, features, targets and training on simulated sessions
(FACTS.md section 1). Entry points: `RobustCapConfig`, `RobustCapNetworks`, `window_inputs`,
`window_targets`, `Trainer`, `save_checkpoint` / `load_checkpoint`."""

from estimator.robustcap.config import RobustCapConfig
from estimator.robustcap.features import window_inputs, windows_from_recording
from estimator.robustcap.networks import RobustCapNetworks, fuse_joints
from estimator.robustcap.targets import window_targets
from estimator.robustcap.training import Trainer, load_checkpoint, save_checkpoint

__all__ = ["RobustCapConfig", "RobustCapNetworks", "Trainer", "fuse_joints", "load_checkpoint",
           "save_checkpoint", "window_inputs", "window_targets", "windows_from_recording"]
