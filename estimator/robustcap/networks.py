"""The RobustCap networks (FACTS.md section 1), each an RNN: Linear in (with dropout on its input and
a ReLU), a 2-layer unidirectional LSTM, Linear out; optionally an init network (PIP-style MLP) that
maps a pose to the LSTM's initial (h, c).

- P1: x_r (72) -> root-relative joints in the root frame (69); init from those joints.
- P2: [x_c, root-normalised Z=1 keypoints, confidences] (171) -> root-relative joints in the camera
  frame (69); init from those joints.
- P3: [fused joints (69), x_r (72)] -> 24 rotations in 6D (144); init from the root-frame joints.
- T1: x_r -> foot contact logits (2); T2: x_r -> root velocity in the root frame (3, m/s); both
  init from the root-frame joints.
- T3: [x_c, Z=1 keypoints, confidences] (171; + the torso's weak-perspective position, 4, with
  `t3_geometry`) -> pelvis position in the camera frame (3, m); init from that position.
`forward` runs a whole sequence (training), `step` one frame carrying the state (streaming): the
same numbers. Fusion, supporting-foot velocity and the translation filter are plain functions.
"""

from __future__ import annotations

import torch
from torch import nn

from estimator.robustcap.config import NETWORKS, RobustCapConfig
from estimator.robustcap.features import GEOMETRY_FEATURES, IMU_FEATURES, KEYPOINT_FEATURES

JOINT_FEATURES = 69  # 23 non-root joints x 3
ROTATION_FEATURES = 24 * 6
VISION_FEATURES = IMU_FEATURES + KEYPOINT_FEATURES  # 171

# (input size, output size, init size) of each network
SHAPES: dict[str, tuple[int, int, int]] = {
    "p1": (IMU_FEATURES, JOINT_FEATURES, JOINT_FEATURES),
    "p2": (VISION_FEATURES, JOINT_FEATURES, JOINT_FEATURES),
    "p3": (JOINT_FEATURES + IMU_FEATURES, ROTATION_FEATURES, JOINT_FEATURES),
    "t1": (IMU_FEATURES, 2, JOINT_FEATURES),
    "t2": (IMU_FEATURES, 3, JOINT_FEATURES),
    "t3": (VISION_FEATURES, 3, 3),
}


def network_shapes(config: RobustCapConfig) -> dict[str, tuple[int, int, int]]:
    """SHAPES under `config`: T3 takes GEOMETRY_FEATURES more inputs with `t3_geometry`."""
    shapes = dict(SHAPES)
    if config.t3_geometry:
        n_in, n_out, n_init = shapes["t3"]
        shapes["t3"] = (n_in + GEOMETRY_FEATURES, n_out, n_init)
    return shapes

# Fusion bounds on sigma (mean keypoint confidence): P1 at or below the low bound, P2 at or above the high one.
FUSION_LOW, FUSION_HIGH = 0.7, 0.8
CONTACT_THRESHOLD = 0.7  # T1 probability above which the supporting foot gives the root velocity (TransPose)
TRANSLATION_GAIN = 0.05  # complementary filter gain per unit sigma
# Where T3 (and the translation) starts online: a person 5 m in front of the camera, camera frame
# (training cameras stand 3-8 m away); training starts T3 there too (RobustCapConfig.t3_from_rest).
REST_POSITION_M = (0.0, 0.0, 5.0)


State = tuple[torch.Tensor, torch.Tensor]


class RNN(nn.Module):
    """Linear in -> ReLU -> LSTM (layers, unidirectional) -> Linear out, with an optional init
    network from a pose to the LSTM's (h, c)."""

    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int = 2, dropout: float = 0.0,
                 n_init: int = 0, init_hidden: int = 128):
        super().__init__()
        self.hidden, self.layers = hidden, layers
        self.drop = nn.Dropout(dropout)
        self.inp = nn.Linear(n_in, hidden)
        self.lstm = nn.LSTM(hidden, hidden, layers, batch_first=True)
        self.out = nn.Linear(hidden, n_out)
        self.init_net = (nn.Sequential(nn.Linear(n_init, init_hidden), nn.ReLU(),
                                       nn.Linear(init_hidden, init_hidden), nn.ReLU(),
                                       nn.Linear(init_hidden, 2 * layers * hidden)) if n_init else None)

    def initial_state(self, batch: int, init: torch.Tensor | None = None) -> State:
        """(h, c), each (layers, B, hidden): from the init network on `init` (B, n_init), zeros without."""
        if init is None or self.init_net is None:
            z = self.inp.weight.new_zeros(self.layers, batch, self.hidden)
            return z, z.clone()
        hc = self.init_net(init).reshape(batch, 2, self.layers, self.hidden).permute(1, 2, 0, 3)
        return hc[0].contiguous(), hc[1].contiguous()

    def forward(self, x: torch.Tensor, init: torch.Tensor | None = None,
                state: State | None = None) -> torch.Tensor:
        """(B, W, n_in) -> (B, W, n_out), from `state` or `initial_state(init)`."""
        y, _ = self.run(x, init, state)
        return y

    def run(self, x: torch.Tensor, init: torch.Tensor | None = None,
            state: State | None = None) -> tuple[torch.Tensor, State]:
        if state is None:
            state = self.initial_state(x.shape[0], init)
        h, state = self.lstm(torch.relu(self.inp(self.drop(x))), state)
        return self.out(h), state

    def step(self, x: torch.Tensor, state: State) -> tuple[torch.Tensor, State]:
        """One frame: (B, n_in) and the state -> (B, n_out) and the next state; the LSTM's own
        equations on its weights (gates i, f, g, o), because nn.LSTM on a one-frame sequence costs
        5-20x more on a CPU (6 ms against 0.3 ms at 256 units, batch 1, one thread)."""
        h0, c0 = state
        inp = torch.relu(self.inp(self.drop(x)))
        hs, cs = [], []
        for k in range(self.layers):
            gates = torch.addmm(getattr(self.lstm, f"bias_ih_l{k}"), inp, getattr(self.lstm, f"weight_ih_l{k}").t())
            gates = torch.addmm(gates + getattr(self.lstm, f"bias_hh_l{k}"), h0[k], getattr(self.lstm, f"weight_hh_l{k}").t())
            i, f, g, o = gates.chunk(4, dim=1)
            c = torch.sigmoid(f) * c0[k] + torch.sigmoid(i) * torch.tanh(g)
            inp = torch.sigmoid(o) * torch.tanh(c)
            hs.append(inp)
            cs.append(c)
        return self.out(inp), (torch.stack(hs), torch.stack(cs))


class RobustCapNetworks(nn.Module):
    """The six networks of one configuration (`p1` ... `t3` attributes, also `nets[name]`)."""

    def __init__(self, config: RobustCapConfig):
        super().__init__()
        self.config = config
        self.nets = nn.ModuleDict({
            name: RNN(n_in, n_out, config.hidden(name), config.layers, config.dropout, n_init, config.init_hidden)
            for name, (n_in, n_out, n_init) in network_shapes(config).items()})

    def __getattr__(self, name: str):
        if name in NETWORKS:
            return self._modules["nets"][name]
        return super().__getattr__(name)

    def parameter_counts(self) -> dict[str, int]:
        return {name: sum(p.numel() for p in net.parameters()) for name, net in self.nets.items()}


def fusion_weight(sigma: torch.Tensor) -> torch.Tensor:
    """Weight of P2 in the fused joints: 0 at sigma <= 0.7, 1 at sigma >= 0.8, linear between."""
    return ((sigma - FUSION_LOW) / (FUSION_HIGH - FUSION_LOW)).clamp(0.0, 1.0)


def fuse_joints(sigma: torch.Tensor, joints_p1: torch.Tensor, joints_p2_root: torch.Tensor) -> torch.Tensor:
    """RobustCap's fusion by sigma: (...) confidences, (..., 69) P1 joints and P2's joints already
    turned into the root frame -> fused joints (root frame)."""
    w = fusion_weight(sigma)[..., None]
    return (1.0 - w) * joints_p1 + w * joints_p2_root


def camera_to_root(joints_cam: torch.Tensor, imu_global_to_camera: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """(B, W, 69) camera-frame joints -> root frame: R_root^T C^T j, with R_root the pelvis estimate
    from the IMU (B, W, 3, 3) and C the calibration (B, 3, 3)."""
    B, W = joints_cam.shape[:2]
    M = root_rot.transpose(-1, -2) @ imu_global_to_camera.transpose(-1, -2)[:, None]
    return torch.einsum("bwij,bwkj->bwki", M, joints_cam.reshape(B, W, -1, 3)).reshape(B, W, -1)


def root_to_camera(joints_root: torch.Tensor, imu_global_to_camera: torch.Tensor, root_rot: torch.Tensor) -> torch.Tensor:
    """Inverse of `camera_to_root`."""
    B, W = joints_root.shape[:2]
    M = imu_global_to_camera[:, None] @ root_rot
    return torch.einsum("bwij,bwkj->bwki", M, joints_root.reshape(B, W, -1, 3)).reshape(B, W, -1)


def supporting_foot_velocity(foot_prev_m: torch.Tensor, foot_m: torch.Tensor, contact_prob: torch.Tensor,
                             t2_velocity_mps: torch.Tensor, dt_s: float) -> torch.Tensor:
    """Root velocity (..., 3) in the frame of the foot positions (TransPose): where the more likely
    foot's contact probability (..., 2) exceeds 0.7, minus that foot's velocity relative to the
    root (it stands still, so the root moves the other way); else T2's velocity. Foot positions
    (..., 2, 3) are root-relative, at the previous and this frame."""
    foot_vel = (foot_prev_m - foot_m) / dt_s                            # root velocity if the foot is fixed
    best = contact_prob.argmax(dim=-1)
    stand = torch.gather(foot_vel, -2, best[..., None, None].expand(*best.shape, 1, 3))[..., 0, :]
    use = contact_prob.max(dim=-1).values > CONTACT_THRESHOLD
    return torch.where(use[..., None], stand, t2_velocity_mps)


def translation_filter(t_prev_m: torch.Tensor, velocity_mps: torch.Tensor, t3_m: torch.Tensor,
                       sigma: torch.Tensor, dt_s: float) -> torch.Tensor:
    """One step of the complementary filter t_k = (1 - a)(t_{k-1} + v_k dt) + a t3_k, a = 0.05 sigma_k
    (all in one frame, e.g. the camera's)."""
    a = (TRANSLATION_GAIN * sigma)[..., None]
    return (1.0 - a) * (t_prev_m + velocity_mps * dt_s) + a * t3_m
