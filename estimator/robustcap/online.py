"""RobustCap as a streaming estimator (FACTS.md section 1; docs/ESTIMATORS.md 'RobustCap').

    est = make("robustcap")                      # the shipped weights (estimator/weights/robustcap.pt)
    est = RobustCapEstimator(weights="w.pt")     # a checkpoint of estimator.robustcap.training
    est = RobustCapEstimator(weights=networks)   # networks in memory (tests: --quick weights)

Per IMU sample: features (x_r, x_c; keypoints through KeypointHold, as in training), P1 and P2 one
LSTM step each, sigma = mean confidence, fusion by sigma (0.7 / 0.8), P3 -> 6D -> local rotations,
the root orientation from the pelvis IMU through the calibration, T1 contact, T2 velocity, the
supporting foot's velocity from FK of this pose (TransPose), T3 the root in the camera frame, the
complementary translation filter, then one Gauss-Newton step of the optimisation
(estimator.robustcap.optimize) whose translation is the filter's state for the next step.

Decisions (the paper and the authors' code leave them open):
- Initial LSTM states: from the skeleton's rest pose (the T-pose of a rig's calibration: what a rig
  knows at start) through the init networks, turned by the first pelvis orientation where a network
  works in the camera frame. Training starts them from each window's first TRUE pose, which a rig
  does not have; the first second of a stream carries a start-up transient.
- Translation start: a rig does not know where the person stands. Until the person is first seen
  (START_MIN_LANDMARKS landmarks of confidence >= START_MIN_CONFIDENCE) the translation is
  REST_POSITION_M (5 m in front of the camera) moved by the velocity; at that step the landmarks of
  this step's pose are fitted to those keypoints (optimize.translation_from_keypoints, a PnP with
  the pose given) and T3 is started from that position through its init network, once per stream.
- P1 feedback (`feedback_p1`): P1's state is re-initialised from P2's joints (turned into P1's frame)
  through P1's init network when vision has been confident (sigma >= P1_FEEDBACK_SIGMA) for
  P1_FEEDBACK_FRAMES consecutive IMU steps AND the two branches disagree (mean joint distance over
  the 23 joints > P1_FEEDBACK_DISAGREEMENT_M), at most once per P1_FEEDBACK_COOLDOWN_S.
- T3's horizon: T3 is trained on 2 s windows from a known start and carries its state rather than
  reading depth from the keypoints (alone it drifts metres within seconds in view: docs/ESTIMATORS.md,
  "T3"). So it is used within that horizon: after the start, while the person is seen confidently
  (sigma >= 0.8) its state is re-initialised every step from this estimate (`t3_refresh`), and it
  carries its own evidence (keypoints, IMU) over the partial occlusions and absences that follow.
- T3 feedback (`feedback_t3`), two parts. (1) The paper's: while sigma < 0.7, T3 is fed the 33
  landmarks of this step's pose (P3's rotations, the predicted translation t_{k-1} + v dt)
  projected on the Z=1 plane, with the confidences the detector gave each landmark while the
  person was last seen confidently (a running mean over steps with sigma >= 0.8; SYNTH_CONFIDENCE
  before any), 0 (and the point 0) for landmarks that project outside the image (a detector sees
  none there: out of view is not occlusion), so that its hidden state keeps following the person
  while unseen. (2) Ours: when the person is seen again (START_MIN_LANDMARKS) after at least
  REENTRY_UNSEEN_S with sigma < 0.7, T3's state restarts from the keypoint fit of this pose, as at
  the start, so that it re-enters at the right place ((1) alone does not keep it there for
  seconds).
- Inputs: an unusable IMU sample (invalid or non-finite) holds that sensor's last usable one
  (`imu_held`); before any usable one, the sensor's bone is taken at rest. Keypoints that are not
  finite or lie more than KEYPOINT_MARGIN image sizes outside the image get confidence 0 (no
  detector reports such points). Every output is checked: a non-finite one returns the last good
  estimate and restores the networks' states (`extra['held_output']`).
Variants (flags of this class, registered in estimator.robustcap): no_feedback_p1, no_feedback_t3,
no_optimization; no_dual_coordinate and vision_only need weights trained with the config flags
`dual_coordinate=False` / `visual_uses_imu=False`; imu_only uses P1, P3, T1 and T2 of the full
weights with TransPose's translation (supporting foot or T2 velocity integrated from the start
position, no vision, no optimisation).
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path

import numpy as np
import roma
import torch

from estimator.interface import CameraFrame, Diagnostics, Estimate, Estimator, ImuSample, RigInfo
from estimator.robustcap.config import VARIANTS, RobustCapConfig
from estimator.robustcap.features import (KeypointHold, NOMINAL_MOUNTS, bone_orientations, hold_frames, imu_features,
                                          t3_input, variant_imu_inputs)
from estimator.robustcap.networks import (FUSION_HIGH, FUSION_LOW, REST_POSITION_M, RobustCapNetworks,
                                          fusion_weight, supporting_foot_velocity, translation_filter)
from estimator.robustcap.optimize import MIN_DEPTH_M, PoseOptimizer, fk_matrices, translation_from_keypoints
from estimator.rotations import matrix_to_quat_wxyz, sixd_to_matrix
from sim.body.anatomy import NUM_IMUS, NUM_LANDMARKS, ROOT_IMU_INDEX
from sim.body.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton
from sim.errors import ConfigError
from sim.frames import matrix_to_quat, quat_to_matrix

REPO = Path(__file__).resolve().parents[2]
WEIGHTS_DIR = REPO / "estimator" / "weights"
WEIGHTS_ENV = "ROBUSTCAP_WEIGHTS_DIR"  # a folder with the weight files below, instead of the shipped ones
WEIGHT_FILES = {v: f"{v}.pt" for v in VARIANTS}  # scripts/train.py's default outputs: estimator/weights/VARIANT.pt
MODES = ("fused", "imu_only", "vision_only")

P1_FEEDBACK_SIGMA = FUSION_HIGH
P1_FEEDBACK_FRAMES = 15            # 0.25 s at 60 Hz of confident vision
P1_FEEDBACK_DISAGREEMENT_M = 0.05  # mean joint distance P1 vs P2 that calls for a re-initialisation
P1_FEEDBACK_COOLDOWN_S = 1.0
SYNTH_CONFIDENCE = 0.9             # landmark confidence of the T3 feedback before a confident frame was seen
VISIBLE_CONF_RATE = 0.1            # running-mean rate of the visible confidences
START_MIN_LANDMARKS = 12           # the translation start needs this many landmarks ...
START_MIN_CONFIDENCE = 0.5         # ... of at least this confidence
REENTRY_UNSEEN_S = 0.5             # T3 feedback: seen again after at least this long with sigma < 0.7
KEYPOINT_MARGIN = 1.0              # keypoints beyond this many image sizes outside the image are dropped
FEET = [JOINT_INDEX["l_foot"], JOINT_INDEX["r_foot"]]
TORSO = [0] + [JOINT_INDEX[n] for n in ("l_hip", "r_hip", "spine1", "spine2", "spine3", "neck", "l_collar",
                                         "r_collar", "l_shoulder", "r_shoulder")]
# Body -> camera rotation of a person upright and facing the camera (body x forward, y left, z up;
# camera x right, y down, z forward): the root orientation before vision_only's P3 says otherwise.
FACING_CAMERA = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])


def weights_path(variant: str = "robustcap") -> Path:
    """Where the weights of `variant` are: $ROBUSTCAP_WEIGHTS_DIR/<file> if that variable is set,
    else the shipped estimator/weights/<file>."""
    if variant not in WEIGHT_FILES:
        raise ConfigError(f"robustcap weights: unknown variant {variant!r} (known: {', '.join(WEIGHT_FILES)})")
    folder = Path(os.environ[WEIGHTS_ENV]) if os.environ.get(WEIGHTS_ENV) else WEIGHTS_DIR
    return folder / WEIGHT_FILES[variant]


def load_networks(weights: str | Path | RobustCapNetworks | None, variant: str = "robustcap") -> RobustCapNetworks:
    """Networks from a checkpoint path, as given, or (None) from `weights_path(variant)`; a missing
    default file is a ConfigError that says how to make it."""
    from estimator.robustcap.training import load_checkpoint

    if isinstance(weights, RobustCapNetworks):
        return weights.eval()
    if weights is None:
        path = weights_path(variant)
        if not path.exists():
            flags = "" if variant == "robustcap" else f" --variant {variant}"
            raise ConfigError(f"robustcap weights '{path}': no such file; train them with "
                              f"`.venv/bin/python scripts/train.py{flags}` (or set {WEIGHTS_ENV} to a folder "
                              f"holding {WEIGHT_FILES[variant]}, or pass weights=PATH)")
        weights = path
    path = Path(weights)
    stat = path.stat() if path.is_file() else None
    if stat is None:
        model, _ = load_checkpoint(weights)  # its own error for a missing file
        return model
    return _load_cached(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, mtime_ns: int, size: int) -> RobustCapNetworks:
    """One RobustCapNetworks per weights file and version, shared by the estimators made from it:
    they keep their recurrent states themselves and run the networks in eval mode without
    gradients, so sharing is safe, and a check or an evaluation that makes many estimators does not
    read the file each time (a rewritten file has another mtime and is read again)."""
    from estimator.robustcap.training import load_checkpoint

    model, _ = load_checkpoint(path)
    return model.eval()


class RobustCapEstimator(Estimator):
    """The online RobustCap estimator and its variants (module docstring). `weights`: a checkpoint
    path, RobustCapNetworks, or None for the shipped weights of the variant's training."""

    def __init__(self, weights: str | Path | RobustCapNetworks | None = None, *, feedback_p1: bool = True,
                 feedback_t3: bool = True, optimization: bool = True, mode: str = "fused",
                 weights_variant: str | None = None):
        if mode not in MODES:
            raise ConfigError(f"robustcap: mode={mode!r}: expected one of {', '.join(MODES)}")
        for name, v in (("feedback_p1", feedback_p1), ("feedback_t3", feedback_t3), ("optimization", optimization)):
            if not isinstance(v, bool):
                raise ConfigError(f"robustcap: {name}={v!r}: expected a bool")
        variant = weights_variant or ("vision_only" if mode == "vision_only" else "robustcap")
        self.model = load_networks(weights, variant)
        cfg: RobustCapConfig = self.model.config
        if weights_variant is not None and cfg.variant != weights_variant:
            raise ConfigError(f"robustcap: weights trained as variant {cfg.variant!r} (dual_coordinate="
                              f"{cfg.dual_coordinate}, visual_uses_imu={cfg.visual_uses_imu}); this estimator "
                              f"needs '{weights_variant}' weights (scripts/train.py --variant {weights_variant})")
        if mode == "vision_only" and cfg.visual_uses_imu:
            raise ConfigError("robustcap vision_only: its weights must be trained with visual_uses_imu=False "
                              "(RobustCapConfig); these were trained with IMU input to the visual networks")
        if mode != "vision_only" and not cfg.visual_uses_imu:
            raise ConfigError(f"robustcap {mode}: weights trained with visual_uses_imu=False are for vision_only")
        self.config = cfg
        self.mode = mode
        self.feedback_p1 = feedback_p1 and mode == "fused"
        self.feedback_t3 = feedback_t3 and mode == "fused"
        self.optimization = optimization and mode == "fused"
        self.skeleton = Skeleton()
        self.offsets = np.asarray(self.skeleton.offsets_m, float)
        rest = self.skeleton.rest_joint_positions()
        self.rest_joints = rest[1:] - rest[0]                   # (23, 3), body axes
        self.optimizer = PoseOptimizer(self.skeleton)
        self.mounts = matrix_to_quat(NOMINAL_MOUNTS.numpy())    # sensor -> body: bone at rest = sensor at its mount
        # the P1 trigger's constants (module docstring), per instance so that studies can vary them
        self.p1_feedback_sigma, self.p1_feedback_frames = P1_FEEDBACK_SIGMA, P1_FEEDBACK_FRAMES
        self.p1_feedback_disagreement_m, self.p1_feedback_cooldown_s = P1_FEEDBACK_DISAGREEMENT_M, P1_FEEDBACK_COOLDOWN_S
        self.t3_refresh = True  # module docstring, "T3's horizon"; a study's switch
        self._rig: RigInfo | None = None

    # ---- reset ----------------------------------------------------------------------------------

    def reset(self, rig: RigInfo) -> None:
        if rig.camera is None or rig.imu_global_to_camera is None:
            raise ConfigError("robustcap: needs a camera and the IMU-global-to-camera calibration "
                              "(its outputs are in the camera frame); this rig has none")
        if not (np.isfinite(rig.imu_rate_hz) and rig.imu_rate_hz > 0):
            raise ConfigError(f"robustcap: rig imu_rate_hz={rig.imu_rate_hz!r} must be > 0")
        self._rig = rig
        self.C = np.asarray(rig.imu_global_to_camera, float)
        self.C_t = torch.tensor(self.C)[None]
        self.dt = 1.0 / float(rig.imu_rate_hz)
        cam = rig.camera
        self.image_size = np.array([cam.width, cam.height], float)
        self.K = np.asarray(cam.K, float)
        self.hold = KeypointHold(cam.K, cam.distortion, hold_frames(rig.imu_rate_hz, self.config.keypoint_hold_s))
        self.q_held = self.mounts.copy()
        self.a_held = np.zeros((NUM_IMUS, 3))
        self.ever_ok = np.zeros(NUM_IMUS, bool)
        self.states: dict | None = None
        self.t: np.ndarray | None = None
        self.foot_prev: np.ndarray | None = None
        self.confident_run = 0
        self.last_p1_feedback_s = -np.inf
        self.visible_conf = np.full(NUM_LANDMARKS, SYNTH_CONFIDENCE)
        self.root_cam = FACING_CAMERA.copy()
        self.t3_started = False
        self.unseen_steps = 0
        self.last_good: Estimate | None = None

    # ---- helpers ----------------------------------------------------------------------------------

    def _sensors(self, imu: ImuSample) -> np.ndarray:
        """Hold each unusable sensor's last usable sample; the held flags."""
        q = np.asarray(imu.orientation, float)
        a = np.asarray(imu.free_accel_mps2, float)
        with np.errstate(invalid="ignore"):
            ok = np.asarray(imu.valid, bool) & np.isfinite(q).all(-1) & np.isfinite(a).all(-1) \
                & (np.linalg.norm(np.nan_to_num(q), axis=-1) > 0.5)
        self.q_held[ok] = q[ok]
        self.a_held[ok] = a[ok]
        self.ever_ok |= ok
        return ~ok

    def _keypoints(self, frame: CameraFrame | None) -> tuple[dict, bool]:
        """KeypointHold features of this step; whether the frame (if any) had a usable keypoint."""
        if frame is None:
            return self.hold.step(None, None), False
        kp = np.asarray(frame.keypoints_px, float)
        with np.errstate(invalid="ignore"):
            conf = np.clip(np.nan_to_num(np.asarray(frame.confidence, float), nan=0.0, posinf=0.0, neginf=0.0), 0, 1)
            lo, hi = -KEYPOINT_MARGIN * self.image_size, (1 + KEYPOINT_MARGIN) * self.image_size
            ok = np.isfinite(kp).all(-1) & (kp >= lo).all(-1) & (kp <= hi).all(-1)
        if not frame.detected:
            ok[:] = False
        conf = np.where(ok, conf, 0.0)
        kp = np.where(ok[:, None], kp, 0.0)
        return self.hold.step(kp, conf), bool((conf > 0).any())

    def _initial_states(self, root_rot: np.ndarray) -> dict:
        """Every LSTM from the rest pose (module docstring), in each network's frame."""
        nets = self.model.nets
        cam_root = self.C @ root_rot if self.mode != "vision_only" else FACING_CAMERA
        rest_root = torch.tensor(self.rest_joints.reshape(1, -1), dtype=torch.float32)
        rest_cam = torch.tensor((self.rest_joints @ cam_root.T).reshape(1, -1), dtype=torch.float32)
        frame = {"root": rest_root, "camera": rest_cam}
        with torch.no_grad():
            return {"p1": nets["p1"].initial_state(1, frame[self.config.p1_frame]),
                    "p2": nets["p2"].initial_state(1, rest_cam),
                    "p3": nets["p3"].initial_state(1, frame[self.config.p3_frame]),
                    "t1": nets["t1"].initial_state(1, frame[self.config.p1_frame]),
                    "t2": nets["t2"].initial_state(1, frame[self.config.p1_frame]),
                    "t3": nets["t3"].initial_state(1, torch.tensor([REST_POSITION_M]))}

    def _root_from_joints(self, local: np.ndarray, joints_cam: np.ndarray) -> np.ndarray:
        """vision_only's root orientation (no IMU): the rotation that best turns the torso joints of
        this pose (P3's rotations, body axes) onto P2's camera-frame joints (Procrustes, roma)."""
        body = np.eye(3)[None].repeat(NUM_JOINTS, 0)
        body[1:] = local[1:]
        _, P = fk_matrices(body, self.offsets)
        src = torch.as_tensor(P[TORSO])
        dst = torch.as_tensor(np.concatenate([np.zeros((1, 3)), joints_cam])[TORSO])
        R = roma.rigid_points_registration(src, dst, compute_scaling=False)[0].numpy()
        if np.isfinite(R).all():
            self.root_cam = R
        return self.root_cam

    def _landmarks_rel(self, G: np.ndarray, P: np.ndarray) -> np.ndarray:
        """(33, 3) landmarks of the pose (global rotations G, root-relative joints P), root-relative."""
        opt = self.optimizer
        return P[opt.lm_body] + np.einsum("kij,kj->ki", G[opt.lm_body], opt.lm_pos)

    def _landmarks_z1(self, G: np.ndarray, P: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(33, 2) landmarks of the pose (global rotations G, root-relative joints P, camera frame) at
        translation t, projected on the Z=1 plane (depth clipped to the optimiser's minimum), and
        (33,) whether each falls inside the image in front of the camera (pinhole bounds check)."""
        lm = self._landmarks_rel(G, P) + t
        z = np.maximum(lm[:, 2], MIN_DEPTH_M)
        xy = lm[:, :2] / z[:, None]
        K = self.K
        uv = xy * np.array([K[0, 0], K[1, 1]]) + np.array([K[0, 2], K[1, 2]])
        inside = (lm[:, 2] > MIN_DEPTH_M) & (uv >= 0).all(-1) & (uv <= self.image_size).all(-1)
        return xy, inside

    # ---- step -------------------------------------------------------------------------------------

    @torch.no_grad()
    def step(self, imu: ImuSample, frame: CameraFrame | None) -> Estimate:
        if self._rig is None:
            raise ConfigError("robustcap: call reset(rig) before step")
        start = time.perf_counter()
        held = self._sensors(imu)
        nets, cfg, mode = self.model.nets, self.config, self.mode
        feats = imu_features(torch.as_tensor(self.q_held)[None], torch.as_tensor(self.a_held)[None], self.C_t,
                             cfg.accel_scale_mps2)
        root_rot = feats["root_rot"][0].numpy()
        parts = {k: v.float() for k, v in variant_imu_inputs(feats["x_r"], feats["x_c"], cfg.dual_coordinate,
                                                             cfg.visual_uses_imu).items()}
        if mode == "imu_only":
            kpf, camera_used = self.hold.step(None, None), False
            sigma = 0.0
        else:
            kpf, camera_used = self._keypoints(frame)
            sigma = float(kpf["sigma"][0])
        if self.states is None:
            self.states = self._initial_states(root_rot)
        prev_states = dict(self.states)
        st = self.states
        conf = kpf["conf"].float()
        cam_root = self.C @ root_rot                                               # pelvis -> camera (IMU)
        timings = {}

        # --- pose branches and fusion
        t0 = time.perf_counter()
        w_vision = float(fusion_weight(torch.tensor(sigma))) if mode == "fused" else (1.0 if mode == "vision_only" else 0.0)
        p1 = p2 = None
        if mode != "vision_only":
            p1, st["p1"] = nets["p1"].step(parts["body"], st["p1"])
        if mode != "imu_only":
            p2_in = torch.cat([parts["visual"], kpf["kp_rel"].reshape(1, -1).float(), conf], dim=-1)
            p2, st["p2"] = nets["p2"].step(p2_in, st["p2"])
        p2_cam = None if p2 is None else p2.double().reshape(-1, 3).numpy()
        p1_np = None if p1 is None else p1.double().reshape(-1, 3).numpy()
        to_p1 = cam_root if cfg.p1_frame == "root" else np.eye(3)                  # P1 frame -> camera
        if mode == "vision_only":
            fused_cam = p2_cam
        elif mode == "imu_only":
            fused_cam = p1_np @ to_p1.T
        else:
            p2_p1frame = p2_cam @ to_p1                                             # camera -> P1's frame
            fused_cam = ((1.0 - w_vision) * p1_np + w_vision * p2_p1frame) @ to_p1.T
        to_p3 = cam_root if cfg.p3_frame == "root" else np.eye(3)
        fused_p3 = torch.tensor((fused_cam @ to_p3).reshape(1, -1), dtype=torch.float32)
        d6, st["p3"] = nets["p3"].step(torch.cat([fused_p3, parts["p3"]], dim=-1), st["p3"])
        local = sixd_to_matrix(d6.double().reshape(NUM_JOINTS, 6)).numpy()
        if mode == "vision_only":
            local[0] = self._root_from_joints(local, p2_cam)
        else:
            local[0] = cam_root
        timings["pose_time_s"] = time.perf_counter() - t0

        # --- translation
        t0 = time.perf_counter()
        G, P = fk_matrices(local, self.offsets)
        contact = np.full(2, 0.5)
        v_cam = np.zeros(3)
        if mode != "vision_only":
            logits, st["t1"] = nets["t1"].step(parts["body"], st["t1"])
            contact = torch.sigmoid(logits).double()[0].numpy()
            v, st["t2"] = nets["t2"].step(parts["body"], st["t2"])
            v_net = v.double()[0].numpy() @ cam_root.T  # T2 is trained on the root-frame velocity in every variant
            feet = P[FEET]
            prev = feet if self.foot_prev is None else self.foot_prev
            v_cam = supporting_foot_velocity(torch.as_tensor(prev), torch.as_tensor(feet), torch.as_tensor(contact),
                                             torch.as_tensor(v_net), self.dt).numpy()
            self.foot_prev = feet
        synth = False
        t3 = None
        start_conf = kpf["conf"][0].numpy()
        start_conf = np.where(start_conf >= START_MIN_CONFIDENCE, start_conf, 0.0)
        seen = (start_conf > 0).sum() >= START_MIN_LANDMARKS
        t3_restart = ""  # "start" / "reentry": T3's state restarted from the keypoint fit at this step
        starting = mode == "fused" and not self.t3_started and seen
        reentering = (self.feedback_t3 and self.t3_started and seen
                      and self.unseen_steps * self.dt >= REENTRY_UNSEEN_S)
        if self.t3_refresh and mode == "fused" and self.t3_started and not reentering and sigma >= FUSION_HIGH \
                and self.t is not None:
            # T3 lives in the horizon it was trained for: while the person is seen confidently its
            # state follows this estimate, so that it carries its own evidence over the next seconds.
            st["t3"] = nets["t3"].initial_state(1, torch.tensor(self.t[None], dtype=torch.float32))
        if starting or reentering:
            # Start (module docstring): where the person is first seen, this pose's landmarks fitted
            # to the confident keypoints; T3 starts from there as it does in training. Re-entry
            # (T3 feedback): T3's state restarts from the same fit.
            t_fit = translation_from_keypoints(self._landmarks_rel(G, P), kpf["kp_z1"][0].numpy(), start_conf,
                                               np.array(REST_POSITION_M) if self.t is None else self.t)
            if t_fit is not None:
                st["t3"] = nets["t3"].initial_state(1, torch.tensor(t_fit[None], dtype=torch.float32))
                if starting:
                    self.t = t_fit - v_cam * self.dt
                self.t3_started = True
                self.unseen_steps = 0
                t3_restart = "start" if starting else "reentry"
        self.unseen_steps = self.unseen_steps + 1 if sigma < FUSION_LOW else 0
        if mode != "imu_only":
            t_pred = (np.array(REST_POSITION_M) if self.t is None else self.t) + v_cam * self.dt
            kp_z1, t3_conf = kpf["kp_z1"].reshape(1, -1).float(), conf
            if self.feedback_t3 and sigma < FUSION_LOW and self.t is not None:
                xy, inside = self._landmarks_z1(G, P, t_pred)
                kp_z1 = torch.tensor((xy * inside[:, None]).reshape(1, -1), dtype=torch.float32)
                t3_conf = torch.tensor((self.visible_conf * inside)[None], dtype=torch.float32)
                synth = True
            self.t3_input = (kp_z1.double().reshape(NUM_LANDMARKS, 2).numpy(), t3_conf.double()[0].numpy())  # inspection
            t3_in = t3_input(parts["visual"], kp_z1.reshape(1, NUM_LANDMARKS, 2), t3_conf, cfg.t3_geometry)
            out, st["t3"] = nets["t3"].step(t3_in, st["t3"])
            t3 = out.double()[0].numpy()
        if mode == "imu_only":
            t = (np.array(REST_POSITION_M) if self.t is None else self.t) + v_cam * self.dt
        elif mode == "vision_only" or self.t is None:
            t = t3
        else:
            t = translation_filter(torch.as_tensor(self.t), torch.as_tensor(v_cam), torch.as_tensor(t3),
                                   torch.tensor(sigma, dtype=torch.float64), self.dt).numpy()
        timings["translation_time_s"] = time.perf_counter() - t0

        # --- optimisation
        t0 = time.perf_counter()
        energy = {}
        if self.optimization:
            target = np.concatenate([np.zeros((1, 3)), fused_cam]) + t
            has_kp = sigma > 0
            bones = bone_orientations(torch.from_numpy(self.q_held)).numpy()       # bone -> IMU global
            res = self.optimizer.step(local, t, target, kpf["kp_z1"][0].numpy() if has_kp else None,
                                      kpf["conf"][0].numpy() if has_kp else None, self.C @ bones, self.ever_ok,
                                      fk=(G, P))
            if np.isfinite(res.local_rotmat).all() and np.isfinite(res.root_pos_m).all():
                local, t = res.local_rotmat, res.root_pos_m
                energy = {"energy_before": res.energy_before, "energy_after_model": res.energy_model}
        timings["optimization_time_s"] = time.perf_counter() - t0

        # --- P1 feedback (acts on the next step)
        fired = False
        if mode == "fused":
            self.confident_run = self.confident_run + 1 if sigma >= self.p1_feedback_sigma else 0
            disagreement = float(np.linalg.norm(p1_np - p2_cam @ to_p1, axis=-1).mean())
            if (self.feedback_p1 and self.confident_run >= self.p1_feedback_frames
                    and disagreement > self.p1_feedback_disagreement_m
                    and imu.time_s - self.last_p1_feedback_s >= self.p1_feedback_cooldown_s):
                init = torch.tensor((p2_cam @ to_p1).reshape(1, -1), dtype=torch.float32)
                st["p1"] = nets["p1"].initial_state(1, init)
                self.last_p1_feedback_s = float(imu.time_s)
                fired = True
            energy["branch_disagreement_m"] = disagreement
            if sigma >= FUSION_HIGH:
                self.visible_conf += VISIBLE_CONF_RATE * (kpf["conf"][0].numpy() - self.visible_conf)

        # --- output
        quats = matrix_to_quat_wxyz(torch.from_numpy(local)).numpy()
        G, P = fk_matrices(local, self.offsets)
        joints = P + t
        # every network's output reaches these (a non-finite state makes its output non-finite at once)
        ok = all(np.isfinite(x).all() for x in (quats, joints, contact))
        diag_extra = {**timings, **energy, "held_output": not ok,
                      "t3_start": t3_restart == "start", "t3_reentry_restart": t3_restart == "reentry"}
        if not ok:
            self.states = prev_states
            if self.last_good is None:
                quats = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_JOINTS, 1))
                quats[0] = matrix_to_quat(FACING_CAMERA)
                t = np.array(REST_POSITION_M)
                joints = fk_matrices(quat_to_matrix(quats), self.offsets)[1] + t
                contact = np.full(2, 0.5)
            else:
                g = self.last_good
                quats, t, joints, contact = (g.local_quat.copy(), g.root_pos_cam_m.copy(), g.joint_pos_cam_m.copy(),
                                             np.asarray(g.diagnostics.contact_prob, float).copy())
        else:
            self.t = t.copy()
        diag = Diagnostics(sigma=float(np.clip(sigma, 0.0, 1.0)), branch_weight_vision=float(w_vision),
                           contact_prob=np.clip(np.asarray(contact, float), 0.0, 1.0), feedback_p1=fired,
                           feedback_t3=synth, imu_held=held, camera_used=camera_used,
                           step_time_s=time.perf_counter() - start, extra=diag_extra)
        est = Estimate(time_s=float(imu.time_s), local_quat=np.array(quats, float), root_quat_cam=np.array(quats[0], float),
                       root_pos_cam_m=np.array(t, float), joint_pos_cam_m=np.array(joints, float), diagnostics=diag)
        if ok:
            self.last_good = est
        return est
