"""Training of the six RobustCap networks on batches of windows (the dataset reader's items).

One step: inputs from observations (estimator.robustcap.features), targets from ground truth
(estimator.robustcap.targets), the authors' missing-keypoint augmentation (whole landmark segments
zeroed per window) on the P2/T3 inputs, every network's loss, one Adam step over all of them.
No extra noise is added: the simulated IMU and detector signals carry their errors already. Each
LSTM starts from its init network on the window's first true pose (PIP's practice); T3 from the
first true root position. P3 learns from the fused P1/P2 joints (detached) it will see at run time
(`p3_on_predictions`), not from the truth. The best validation weights are kept per network.
T3 (`t3_from_rest`): a rig does not know where the person stands, so the online estimator starts
T3 from REST_POSITION_M; training starts it there in half the windows and from the true position
moved by T3_INIT_NOISE_M (per axis, normal) in the others, and validates from REST_POSITION_M, so
that T3 learns to find the position from the keypoints instead of carrying its initial state.
`networks` (Trainer, batch_losses): train a subset, e.g. T3 alone on top of trained weights
(scripts/train.py --finetune); the other networks are left as they are and not even run.
The variant flags (`dual_coordinate`, `visual_uses_imu`) choose each network's IMU input and frames
(`features.variant_imu_inputs`, `p3_joint_input`, `RobustCapConfig.p1_frame` / `p3_frame`).
Checkpoints hold the configuration, the weights and a manifest (dataset manifest, seeds, commit).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Iterator
from pathlib import Path

import torch

from sim.atomic import atomic_path
from sim.errors import ConfigError
from estimator.robustcap import losses
from estimator.robustcap.config import NETWORKS, RobustCapConfig
from estimator.robustcap.features import assemble_vision, occlude_segments, variant_imu_inputs, window_inputs
from estimator.robustcap.networks import REST_POSITION_M, RobustCapNetworks, camera_to_root, fuse_joints
from estimator.robustcap.targets import window_targets

CHECKPOINT_FORMAT = 1
LOSS_NAMES = ("p1", "p2", "p3_rot", "p3_fk", "t1", "t2", "t3")
NET_OF_LOSS = {"p1": "p1", "p2": "p2", "p3_rot": "p3", "p3_fk": "p3", "t1": "t1", "t2": "t2", "t3": "t3"}
T3_INIT_NOISE_M = (0.5, 0.3, 1.5)  # x right, y down, z depth: training cameras stand 3-8 m away


def t3_initial_position(config: RobustCapConfig, true_start_m: torch.Tensor,
                        generator: torch.Generator | None) -> torch.Tensor:
    """(B, 3) T3's initial position for windows starting at `true_start_m` (module docstring):
    the truth without `t3_from_rest`; else REST_POSITION_M for validation (generator None) and, in
    training, REST_POSITION_M or the truth plus noise, half and half."""
    if not config.t3_from_rest:
        return true_start_m
    rest = torch.tensor(REST_POSITION_M, dtype=true_start_m.dtype).expand_as(true_start_m)
    if generator is None:
        return rest
    B = true_start_m.shape[0]
    noise = torch.randn(B, 3, generator=generator, dtype=true_start_m.dtype) * torch.tensor(T3_INIT_NOISE_M)
    from_rest = torch.rand(B, 1, generator=generator) < 0.5
    return torch.where(from_rest, rest, true_start_m + noise)


def batch_losses(model: RobustCapNetworks, window: dict[str, torch.Tensor],
                 generator: torch.Generator | None = None,
                 networks: tuple[str, ...] = NETWORKS) -> dict[str, torch.Tensor]:
    """The losses of `networks` (default all) on a batch of windows; `generator` given: the
    occlusion augmentation and T3's initial position are drawn from it (training), None: the
    inputs as they are (validation)."""
    cfg = model.config
    x = window_inputs(window, cfg.accel_scale_mps2, cfg.keypoint_hold_s, cfg.t3_geometry)
    y = window_targets(window)
    kp_rel, kp_z1, conf = x["kp_rel"], x["kp_z1"], x["conf"]
    if generator is not None and cfg.occlusion_prob > 0:
        kp_rel, kp_z1, conf = occlude_segments(kp_rel, kp_z1, conf, cfg.occlusion_prob, generator)
    imu = variant_imu_inputs(x["x_r"], x["x_c"], cfg.dual_coordinate, cfg.visual_uses_imu)
    vision = assemble_vision(imu["visual"], kp_rel, kp_z1, conf, cfg.t3_geometry)
    sigma = conf.mean(dim=-1)
    joints = {"root": y["joints_root"], "camera": y["joints_cam"]}
    p1_target, p3_joints_true = joints[cfg.p1_frame], joints[cfg.p3_frame]
    first_p1, first_p3 = p1_target[:, 0], p3_joints_true[:, 0]
    out: dict[str, torch.Tensor] = {}
    p1 = p2 = None
    if "p1" in networks or "p3" in networks:
        p1 = model.p1(imu["body"], init=first_p1)
        out["p1"] = losses.joint_loss(p1, p1_target)
    if "p2" in networks or "p3" in networks:
        p2 = model.p2(vision["p2_in"], init=y["joints_cam"][:, 0])
        out["p2"] = losses.joint_loss(p2, y["joints_cam"])
    if "p3" in networks:
        C = window["imu_global_to_camera"].float()
        if cfg.p3_on_predictions:
            fused = p3_joint_input(cfg, sigma, p1.detach(), p2.detach(), C, x["root_rot"])
        else:
            fused = p3_joints_true
        p3 = model.p3(torch.cat([fused, imu["p3"]], dim=-1), init=first_p3)
        rot, fk = losses.rotation_losses(p3, y["rot6d"], y["bone_offsets_m"], y["joints_root"])
        out["p3_rot"], out["p3_fk"] = cfg.rotation_weight * rot, cfg.fk_weight * fk
    if "t1" in networks:
        out["t1"] = losses.contact_loss(model.t1(imu["body"], init=first_p1), y["contact"])
    if "t2" in networks:
        out["t2"] = losses.vector_loss(model.t2(imu["body"], init=first_p1), y["root_vel_root_mps"])
    if "t3" in networks:
        t3_start = t3_initial_position(cfg, y["root_pos_cam_m"][:, 0], generator)
        out["t3"] = losses.vector_loss(model.t3(vision["t3_in"], init=t3_start), y["root_pos_cam_m"])
    return {k: v for k, v in out.items() if NET_OF_LOSS[k] in networks}


def p3_joint_input(config: RobustCapConfig, sigma: torch.Tensor, joints_p1: torch.Tensor, joints_p2_cam: torch.Tensor,
                   imu_global_to_camera: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """P3's joint input (B, W, 69) in `config.p3_frame` from P1's joints (in `config.p1_frame`) and
    P2's camera-frame joints: the fusion by sigma in the root frame (robustcap: P2 turned by the
    calibration and the IMU root), in the camera frame without dual coordinates, and P2's joints
    alone when the visual networks see no IMU (vision_only: no P1, no IMU root to turn them with)."""
    if not config.visual_uses_imu:
        return joints_p2_cam
    if not config.dual_coordinate:
        return fuse_joints(sigma, joints_p1, joints_p2_cam)
    return fuse_joints(sigma, joints_p1, camera_to_root(joints_p2_cam, imu_global_to_camera, root_rot))


def net_losses(loss: dict[str, float]) -> dict[str, float]:
    """Per-network totals (P3: rotation + FK terms) of a loss dict, for the networks it has."""
    out = {n: 0.0 for n in NETWORKS if any(NET_OF_LOSS[k] == n for k in loss)}
    for k, v in loss.items():
        out[NET_OF_LOSS[k]] += float(v)
    return out


class Trainer:
    """Adam over the trained networks (`networks`, default all six; their parameters are disjoint:
    P3's input is detached), a seeded generator for the augmentation, and the best validation
    weights per network."""

    def __init__(self, config: RobustCapConfig, model: RobustCapNetworks | None = None,
                 networks: tuple[str, ...] = NETWORKS):
        unknown = sorted(set(networks) - set(NETWORKS))
        if unknown or not networks:
            raise ConfigError(f"Trainer networks={networks!r}: give some of {', '.join(NETWORKS)}")
        torch.manual_seed(config.seed)  # weight init: nn.Module draws from torch's global generator
        self.config = config
        self.model = model or RobustCapNetworks(config)
        self.networks = tuple(n for n in NETWORKS if n in networks)
        params = [p for n in self.networks for p in self.model.nets[n].parameters()]
        self.optimizer = torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay)
        self.generator = torch.Generator().manual_seed(config.seed)
        self.best_val = dict.fromkeys(self.networks, math.inf)
        self.best_state = {n: copy.deepcopy(net.state_dict()) for n, net in self.model.nets.items()}
        self.steps = 0

    def train_step(self, window: dict[str, torch.Tensor]) -> dict[str, float]:
        self.model.train()
        loss = batch_losses(self.model, window, self.generator, self.networks)
        total = sum(loss.values())
        values = {k: float(v.detach()) for k, v in loss.items()}
        if not torch.isfinite(total):
            raise FloatingPointError(f"training step {self.steps}: loss is not finite ({values})")
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.config.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_([p for g in self.optimizer.param_groups for p in g["params"]],
                                           self.config.grad_clip)
        self.optimizer.step()
        self.steps += 1
        return values

    @torch.no_grad()
    def evaluate(self, windows: Iterable[dict[str, torch.Tensor]]) -> dict[str, float]:
        """Mean losses of the trained networks over batches (dropout off, no augmentation)."""
        self.model.eval()
        sums, n = {}, 0
        for window in windows:
            for k, v in batch_losses(self.model, window, networks=self.networks).items():
                sums[k] = sums.get(k, 0.0) + float(v)
            n += 1
        if n == 0:
            raise ConfigError("evaluate: no validation batches")
        return {k: v / n for k, v in sums.items()}

    def keep_best(self, val: dict[str, float]) -> list[str]:
        """Store the weights of each trained network whose validation loss improved; their names."""
        improved = []
        for name, value in net_losses(val).items():
            if name in self.networks and value < self.best_val[name]:
                self.best_val[name] = value
                self.best_state[name] = copy.deepcopy(self.model.nets[name].state_dict())
                improved.append(name)
        return improved

    def load_best(self) -> None:
        for name, state in self.best_state.items():
            self.model.nets[name].load_state_dict(state)

    def fit(self, batches: Iterator[dict[str, torch.Tensor]], steps: int,
            val_batches: list[dict[str, torch.Tensor]] | None = None, val_every: int | None = None,
            progress: bool = True) -> list[dict]:
        """`steps` training steps from `batches` (an endless iterator), validating every
        `val_every` steps (default: the configuration's) and at the end; the best validation
        weights are loaded at the end. Returns the log: one dict per validation (step, train losses
        averaged since the last, val, the networks that improved)."""
        from tqdm import tqdm

        val_every = val_every or self.config.val_every
        log, acc, n = [], {}, 0
        bar = tqdm(range(steps), disable=not progress, unit="step", dynamic_ncols=True)
        for i in bar:
            loss = self.train_step(next(batches))
            for k, v in loss.items():
                acc[k] = acc.get(k, 0.0) + v
            n += 1
            bar.set_postfix({k: f"{v:.3g}" for k, v in net_losses(loss).items()}, refresh=False)
            if val_batches is not None and ((i + 1) % val_every == 0 or i + 1 == steps):
                val = self.evaluate(val_batches)
                entry = {"step": self.steps, "train": {k: v / n for k, v in acc.items()}, "val": val,
                         "improved": self.keep_best(val)}
                log.append(entry)
                bar.write(f"step {self.steps}: val " + " ".join(f"{k} {v:.4g}" for k, v in net_losses(val).items()))
                acc, n = {}, 0
        if val_batches is not None:
            self.load_best()
        return log


def save_checkpoint(path: str | Path, model: RobustCapNetworks, manifest: dict | None = None) -> Path:
    """Write the configuration, the weights and `manifest` (JSON-able: dataset manifest, seeds,
    commit, log...) atomically to one torch file."""
    payload = {"format": CHECKPOINT_FORMAT, "config": model.config.to_dict(),
               "state_dict": model.state_dict(), "manifest": manifest or {}}
    path = Path(path)
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def load_checkpoint(path: str | Path) -> tuple[RobustCapNetworks, dict]:
    """(networks in eval mode, manifest) from `save_checkpoint`'s file; a ConfigError naming the
    file for anything else."""
    path = Path(path)
    where = f"checkpoint '{path}'"
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ConfigError(f"{where}: no such file") from None
    except Exception as exc:  # torch raises many kinds on a corrupt file
        raise ConfigError(f"{where}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{where}: not a RobustCap checkpoint of format {CHECKPOINT_FORMAT}")
    model = RobustCapNetworks(RobustCapConfig.from_dict(payload["config"], f"{where}: config"))
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise ConfigError(f"{where}: weights do not match the configuration ({exc})") from None
    model.eval()
    return model, payload["manifest"]


def training_manifest(config: RobustCapConfig, dataset_manifest: dict | None = None, **extra) -> dict:
    """What a checkpoint says about how it was made: configuration, seed, dataset manifest, package
    versions and commit (sim.datasets.build.created_by), plus `extra` (log, steps)."""
    from sim.datasets.build import created_by

    return {"config": config.to_dict(), "seed": config.seed, "dataset_manifest": dataset_manifest,
            "created_by": created_by(), **extra}
