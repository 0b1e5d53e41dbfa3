"""Sizes and training settings of the RobustCap networks, as one dataclass with a JSON round trip.

`RobustCapConfig.quick()` trains tiny models in seconds (tests, `--quick`); `default()` is sized so
that all six networks together step well above 120 frames/s on one CPU thread and train in about
an hour on a 2-core machine (figures: `scripts/benchmark_robustcap.py`, report of issue 9).
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass
from pathlib import Path

from sim.atomic import write_text_atomic
from sim.errors import ConfigError

NETWORKS = ("p1", "p2", "p3", "t1", "t2", "t3")
# Variants that need their own weights, as config flags (the others, e.g. no_feedback_*, differ at run time only):
# vision_only: P2/T3 see no IMU (their x_c part is zeros; P3's x_r part too), so pose comes from the camera alone;
# no_dual_coordinate: the paper's "w/o dual coordinate" ablation, every network on camera-frame IMU inputs.
VARIANTS: dict[str, dict[str, bool]] = {
    "robustcap": {},
    "vision_only": {"visual_uses_imu": False},
    "no_dual_coordinate": {"dual_coordinate": False},
}
_VARIANT_DEFAULTS = {"dual_coordinate": True, "visual_uses_imu": True}


@dataclass(frozen=True)
class RobustCapConfig:
    """Hidden sizes per network (each an RNN: Linear in, `layers`-layer LSTM, Linear out), the init
    networks' width, dropout, and the training settings. Units in the names."""

    p1_hidden: int = 128
    p2_hidden: int = 160
    p3_hidden: int = 128
    t1_hidden: int = 64
    t2_hidden: int = 64
    t3_hidden: int = 128
    init_hidden: int = 96           # width of the MLP mapping a pose to an LSTM's (h, c)
    layers: int = 2
    dropout: float = 0.2            # on each RNN's input (the authors use 0.4 at 512-1280 units)
    # features
    accel_scale_mps2: float = 30.0  # accelerations are divided by this (TransPose's acc_scale)
    keypoint_hold_s: float = 0.1    # a camera frame's keypoints stand for this long at the IMU rate
    # training
    window_frames: int = 120
    batch_size: int = 32
    train_steps: int = 3000         # 11.5 M frames: about 40 min per variant, two variants at once on 2 cores
    val_every: int = 200
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    rotation_weight: float = 1.0    # P3: 1 * rotation MSE ...
    fk_weight: float = 100.0        # ... + 100 * FK-position MSE (FACTS.md section 1)
    occlusion_prob: float = 0.3     # per window and segment: zero the segment's keypoints (authors' masking)
    p3_on_predictions: bool = True  # P3 learns from the fused P1/P2 joints it will see, not the truth
    # T3 options, off in the shipped weights: both were tried and left T3 a worse position source than
    # the optimisation's keypoint fit (docs/ESTIMATORS.md, "T3"); quick() sets them so that tests cover them
    t3_from_rest: bool = False      # training starts T3 from the rest position or a perturbed truth (training.py)
    t3_geometry: bool = False       # T3 also gets the torso's weak-perspective position (features.keypoint_geometry)
    # ablations (VARIANTS), read alike by training and by the online estimator
    dual_coordinate: bool = True    # False: P1, T1, T2 and P3 take x_c for x_r; P1 and the fused joints in the camera frame
    visual_uses_imu: bool = True    # False: P2 and T3 get zeros for x_c, P3 zeros for x_r; P3 takes P2's camera-frame joints
    seed: int = 0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            kind = f.type if isinstance(f.type, type) else {"int": int, "float": float, "bool": bool}[f.type]
            ok = (isinstance(value, bool) if kind is bool else
                  isinstance(value, (int, float)) and not isinstance(value, bool) if kind is float else
                  isinstance(value, int) and not isinstance(value, bool))
            if not ok:
                raise ConfigError(f"RobustCapConfig.{f.name}={value!r}: expected {kind.__name__}")
        for name in [f"{n}_hidden" for n in NETWORKS] + ["init_hidden", "layers", "window_frames", "batch_size",
                                                             "train_steps", "val_every"]:
            if getattr(self, name) < 1:
                raise ConfigError(f"RobustCapConfig.{name}={getattr(self, name)!r}: must be >= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"RobustCapConfig.dropout={self.dropout!r}: must be in [0, 1)")
        if not 0.0 <= self.occlusion_prob <= 1.0:
            raise ConfigError(f"RobustCapConfig.occlusion_prob={self.occlusion_prob!r}: must be in [0, 1]")
        for name in ("accel_scale_mps2", "learning_rate"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"RobustCapConfig.{name}={getattr(self, name)!r}: must be > 0")
        for name in ("keypoint_hold_s", "weight_decay", "grad_clip", "rotation_weight", "fk_weight"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"RobustCapConfig.{name}={getattr(self, name)!r}: must be >= 0")
        if self.seed < 0:
            raise ConfigError(f"RobustCapConfig.seed={self.seed!r}: must be >= 0")

    @staticmethod
    def default() -> "RobustCapConfig":
        return RobustCapConfig()

    @staticmethod
    def quick() -> "RobustCapConfig":
        """Tiny networks for tests and `--quick` runs (seconds)."""
        return RobustCapConfig(p1_hidden=32, p2_hidden=32, p3_hidden=32, t1_hidden=16, t2_hidden=16,
                               t3_hidden=24, init_hidden=32, dropout=0.0, window_frames=60, batch_size=8,
                               train_steps=50, val_every=25, learning_rate=3e-3, t3_from_rest=True,
                               t3_geometry=True)

    def hidden(self, net: str) -> int:
        return getattr(self, f"{net}_hidden")

    def with_variant(self, name: str) -> "RobustCapConfig":
        """This configuration with the flags of a trained variant (VARIANTS); ConfigError for another name."""
        if name not in VARIANTS:
            raise ConfigError(f"variant '{name}': unknown; trained variants are {', '.join(VARIANTS)}")
        return dataclasses.replace(self, **VARIANTS[name])

    @property
    def variant(self) -> str | None:
        """The name of the variant whose flags this configuration has (None: another combination)."""
        for name, flags in VARIANTS.items():
            if all(getattr(self, k) == v for k, v in {**_VARIANT_DEFAULTS, **flags}.items()):
                return name
        return None

    @property
    def p1_frame(self) -> str:
        """Frame of P1's joints, of its init pose and of T1/T2's init pose: "root" or "camera"."""
        return "root" if self.dual_coordinate else "camera"

    @property
    def p3_frame(self) -> str:
        """Frame of P3's joint input and init pose: "root" only with both dual coordinates and IMU in
        the visual networks (vision_only has no IMU to turn P2's camera-frame joints with)."""
        return "root" if self.dual_coordinate and self.visual_uses_imu else "camera"

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(data: dict, where: str = "robustcap config") -> "RobustCapConfig":
        """Inverse of `to_dict`; unknown keys and wrong types are a ConfigError naming `where` and the key."""
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected an object of settings, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(RobustCapConfig)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{where}: {unknown[0]}: unknown key; RobustCapConfig takes {', '.join(sorted(known))}")
        hints = typing.get_type_hints(RobustCapConfig)
        values = {k: (float(v) if hints[k] is float and isinstance(v, int) and not isinstance(v, bool) else v)
                  for k, v in data.items()}
        try:
            return RobustCapConfig(**values)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    def save(self, path: str | Path) -> Path:
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @staticmethod
    def load(path: str | Path) -> "RobustCapConfig":
        path = Path(path)
        where = f"config file '{path}'"
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{where}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{where}: cannot be read as JSON ({exc})") from None
        return RobustCapConfig.from_dict(data, where)
