"""RobustCap's per-frame optimisation (FACTS.md section 1), run online: one damped Gauss-Newton step
over (pose, translation) of

    E = 1 E_2D + 1 E_3D + 30 E_prior + 15.2 E_angle + 0.5 E_ori + W_TRANSLATION |dt|^2
    (the paper: 0.1 E_prior and no translation term; see W_PRIOR, W_TRANSLATION)

started from the networks' estimate of this frame (P3's rotations, the filtered translation).

Why Gauss-Newton and not `torch.optim.LBFGS(max_iter=1)`: every term is a sum of squared residuals,
and the first L-BFGS iteration has no curvature history (it is a gradient step of length
lr * min(1, 1/|g|_1), and the history cannot carry over to the next frame's different problem), so
one L-BFGS iteration barely moves; one Gauss-Newton step uses the curvature of the residuals and, with
the kinematic chain's geometric Jacobian written out (a rotation increment of body a moves a point p
of its subtree by w x (p - p_a)), costs well under a millisecond in numpy (no autograd graph).

Terms (all residuals in metres or radians, so the paper's weights keep their meaning):
- E_2D: the 33 landmarks (sim.body.anatomy sites on the estimator's skeleton) projected on the Z=1
  plane against the keypoints there, each weighted by its confidence, times the current root depth
  (a Z=1 error of 0.01 at 4 m is 4 cm: metres at the person, comparable with E_3D);
- E_3D: the 24 joints relative to the pelvis against the network's fused root-relative joints,
  camera frame (relative, so that it shapes the pose and leaves the translation to E_2D and the filter);
- E_prior: the pose's closeness to the network pose, the rotation increment of every body (the step
  starts at the network pose, so the residual is the increment itself);
- E_angle: knee and elbow bending prior, the hinge's flexion angle beyond straight in the wrong
  direction (hyperextension; sim.body.skeleton.JOINT_LIMITS orders: knee YXZ flexion about y,
  elbow ZXY flexion about z with opposite signs left and right);
- E_ori: the six instrumented segments' orientations against their IMU bone orientations
  (nominal straps, camera frame), the rotation vector of R_body R_imu^T.
Parameters: a rotation increment per body (24 x 3, camera frame, applied to the body and its subtree
through the cumulative increments of its ancestors) and a translation increment (3): 75 unknowns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import roma
import torch

from sim.body.anatomy import IMU_BODY, IMU_NAMES, landmark_sites
from sim.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, Skeleton

# The paper's weights but E_prior's: at 0.1 one step bends the pose to fit 2D keypoints of a body
# whose proportions the estimator does not know (the mean skeleton's landmarks against the subject's)
# and to the detector's jitter. On two walk_eval test sessions (root-relative E_3D) in-view
# PA-MPJPE was 32/32 mm at 0.1, 28/27 at 10, 26/24 at 30 and 23/22 without the optimisation, while
# TE was 99/71 cm at 0.1, 100/75 at 10, 100/76 at 30 and 194/239 without (weights of an earlier run).
W_2D, W_3D, W_PRIOR, W_ANGLE, W_ORI = 1.0, 1.0, 30.0, 15.2, 0.5
# The translation's prior (the paper has none), 0 by default. Without a prior on its increment one
# Gauss-Newton step sets the translation from the 2D keypoints alone every frame (about 33 confident
# landmarks pull it with a weight of about 33 per m^2 across the view, far less in depth): T3, the
# filter and the T3 feedback then have no say, and the detector's noise goes into the output
# (jitter about 15,000-20,000 m/s^3 in view against 700 without the step). A weight of 3 halves the
# jitter and gives T3 a say, but on the evaluation sets it raised TE where it counts (reentry_eval:
# 63 -> 71 cm in view, 2 s after re-entry 182 -> 200 with no_feedback_t3 at 197; test split hidden:
# 164 -> 186 cm) while it lowered it in some scenarios (occlusion_walk in view 14 -> 12,
# fast_motion 31 -> 24): docs/ESTIMATORS.md, "Optimisation"; scripts/study_translation_prior.py.
W_TRANSLATION = 0.0
DAMPING = 1e-4          # Levenberg term on the normal equations (the prior already regularises the rotations)
MAX_ROTATION_RAD = 0.3  # a step's increment per body and of the translation is clipped to these
MAX_TRANSLATION_M = 0.3
MIN_DEPTH_M = 0.2       # landmarks nearer the camera plane than this give no 2D residual
# (joint, flexion axis in the parent frame, sign of flexion): knee YXZ -> first angle about y; elbow ZXY -> about z.
HINGES = (("l_knee", 1, 1.0), ("r_knee", 1, 1.0), ("l_elbow", 2, -1.0), ("r_elbow", 2, 1.0))


def _ancestry() -> tuple[np.ndarray, np.ndarray]:
    """(24, 24) masks: [k, a] = body a's rotation moves joint k (a a strict ancestor of k), and
    [k, a] = a is k or one of its ancestors (the bodies whose increments compose body k's)."""
    strict = np.zeros((NUM_JOINTS, NUM_JOINTS))
    for k in range(NUM_JOINTS):
        a = PARENTS[k]
        while a >= 0:
            strict[k, a] = 1.0
            a = PARENTS[a]
    return strict, strict + np.eye(NUM_JOINTS)


STRICT, SELF_AND_UP = _ancestry()


def fk_matrices(local_rotmat: np.ndarray, offsets_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(24, 3, 3) local rotations (joint 0: the root) and (24, 3) offsets -> global rotations (24, 3, 3)
    and root-relative joint positions (24, 3) (the recursion of targets.fk_positions, in numpy: small
    arrays cost microseconds here against tens in torch)."""
    G = np.empty_like(local_rotmat)
    P = np.zeros((NUM_JOINTS, 3))
    G[0] = local_rotmat[0]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        P[j] = P[p] + G[p] @ offsets_m[j]
        G[j] = G[p] @ local_rotmat[j]
    return G, P


def translation_from_keypoints(landmarks_rel_m: np.ndarray, keypoints_z1: np.ndarray, confidence: np.ndarray,
                               start_m: np.ndarray, iterations: int = 10) -> np.ndarray | None:
    """The root translation (3,) that best projects the root-relative landmarks (33, 3) of a known
    pose (camera frame) onto the Z=1 keypoints (33, 2), confidence-weighted: Gauss-Newton on the
    3 unknowns from `start_m` (a pinhole PnP with the rotation given). None when fewer than 4
    landmarks have confidence or the fit does not end in front of the camera."""
    use = confidence > 0
    if use.sum() < 4:
        return None
    L, k, w = landmarks_rel_m[use], keypoints_z1[use], np.sqrt(confidence[use])
    t = np.asarray(start_m, float).copy()
    for _ in range(iterations):
        p = L + t
        z = np.maximum(p[:, 2], MIN_DEPTH_M)
        proj = p[:, :2] / z[:, None]
        r = ((proj - k) * w[:, None]).reshape(-1)
        J = np.zeros((len(p), 2, 3))
        J[:, 0, 0] = J[:, 1, 1] = 1.0 / z
        J[:, :, 2] = -proj / z[:, None]
        J = (J * w[:, None, None]).reshape(-1, 3)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        t = t + step
        if np.linalg.norm(step) < 1e-4:
            break
    ok = np.isfinite(t).all() and (L[:, 2] + t[2] > MIN_DEPTH_M).all()
    return t if ok else None


@dataclass(frozen=True)
class OptimizationResult:
    local_rotmat: np.ndarray  # (24, 3, 3), joint 0 the root in the camera frame
    root_pos_m: np.ndarray    # (3,)
    energy_before: float
    energy_model: float       # the linearised energy after the step (what the step minimised)
    terms: dict


class PoseOptimizer:
    """One Gauss-Newton step of the energy above for one skeleton (the estimator's mean shape);
    `translation_weight`: W_TRANSLATION unless a study varies it."""

    def __init__(self, skeleton: Skeleton | None = None, translation_weight: float = W_TRANSLATION):
        skel = skeleton or Skeleton()
        self.offsets = np.asarray(skel.offsets_m, float)
        sites = landmark_sites(skel)
        self.lm_body = np.array([JOINT_INDEX[s.body] for s in sites])
        self.lm_pos = np.stack([np.asarray(s.pos, float) for s in sites])
        self.imu_body = np.array([JOINT_INDEX[IMU_BODY[n]] for n in IMU_NAMES])
        # Which body increments move each point: joints by their strict ancestors, landmarks by their body and up.
        self.point_mask = np.concatenate([STRICT, SELF_AND_UP[self.lm_body]])      # (57, 24)
        self.hinge_joint = np.array([JOINT_INDEX[j] for j, _, _ in HINGES])
        self.hinge_axis = np.array([a for _, a, _ in HINGES])
        self.hinge_sign = np.array([s for _, _, s in HINGES])
        self.H_prior = np.diag(np.r_[np.full(3 * NUM_JOINTS, W_PRIOR), np.full(3, translation_weight)]) + DAMPING * np.eye(75)

    def flexion_rad(self, local_rotmat: np.ndarray) -> np.ndarray:
        """(4,) knee/elbow flexion angles (HINGES order, flexion positive): the first intrinsic angle of
        YXZ (atan2(R02, R22)) for knees, of ZXY (atan2(-R01, R11)) for elbows, times the side's sign."""
        L = local_rotmat[self.hinge_joint]
        knee = np.arctan2(L[:, 0, 2], L[:, 2, 2])
        elbow = np.arctan2(-L[:, 0, 1], L[:, 1, 1])
        return np.where(self.hinge_axis == 1, knee, elbow) * self.hinge_sign

    def step(self, local_rotmat: np.ndarray, root_pos_m: np.ndarray, target_joints_m: np.ndarray,
             keypoints_z1: np.ndarray | None, confidence: np.ndarray | None,
             imu_bone_rotmat: np.ndarray | None, imu_ok: np.ndarray | None,
             fk: tuple[np.ndarray, np.ndarray] | None = None) -> OptimizationResult:
        """One step from the network pose `local_rotmat` (24, 3, 3) at `root_pos_m` (3,) (camera frame).
        target_joints_m (24, 3): the network's joints in the camera frame (E_3D); keypoints_z1 (33, 2)
        and confidence (33,) on the Z=1 plane, or None (no E_2D); imu_bone_rotmat (6, 3, 3) the IMU
        bone orientations in the camera frame and imu_ok (6,) which to use, or None (no E_ori); `fk`:
        fk_matrices(local_rotmat) if the caller has it."""
        G, P = fk if fk is not None else fk_matrices(local_rotmat, self.offsets)
        P = P + root_pos_m
        lm = P[self.lm_body] + (G[self.lm_body] @ self.lm_pos[:, :, None])[:, :, 0]
        points = np.concatenate([P, lm])                                          # (57, 3)
        origins = P                                                               # body a rotates about joint a
        d = (points[:, None, :] - origins[None, :, :]) * self.point_mask[:, :, None]  # (57, 24, 3)
        # d(point)/d(w_a) = w_a x d = -[d]x w_a (masked: a moves the point); then the translation columns.
        Jw = np.zeros((len(points), 3, NUM_JOINTS, 3))
        Jw[:, 0, :, 1], Jw[:, 0, :, 2] = d[..., 2], -d[..., 1]
        Jw[:, 1, :, 0], Jw[:, 1, :, 2] = -d[..., 2], d[..., 0]
        Jw[:, 2, :, 0], Jw[:, 2, :, 1] = d[..., 1], -d[..., 0]
        Jw = Jw.reshape(len(points), 3, 3 * NUM_JOINTS)                          # (57, 3, 72)
        J_pts = np.concatenate([Jw, np.broadcast_to(np.eye(3), (len(points), 3, 3))], axis=2)  # (57, 3, 75)
        rows, res, terms = [], [], {}

        # Root-relative: the target's placement is this frame's filtered translation itself, so an
        # absolute residual would move the translation by the pose mismatch every frame (a drift
        # while unseen); the translation answers to E_2D and the filter only.
        r3 = ((P - P[0]) - (target_joints_m - target_joints_m[0])) * np.sqrt(W_3D)
        rows.append((J_pts[:NUM_JOINTS] - J_pts[0]).reshape(-1, 75) * np.sqrt(W_3D))
        res.append(r3.reshape(-1))
        terms["e_3d"] = float(r3.ravel() @ r3.ravel())

        if keypoints_z1 is not None and confidence is not None:
            z = lm[:, 2]
            use = (confidence > 0) & (z > MIN_DEPTH_M)
            if use.any():
                depth = max(float(root_pos_m[2]), MIN_DEPTH_M)
                zu = z[use]
                proj = lm[use, :2] / zu[:, None]
                w = np.sqrt(W_2D * confidence[use]) * depth
                r2 = (proj - keypoints_z1[use]) * w[:, None]
                Jpi = np.zeros((len(zu), 2, 3))
                Jpi[:, 0, 0] = Jpi[:, 1, 1] = 1.0 / zu
                Jpi[:, :, 2] = -proj / zu[:, None]
                J2 = (Jpi @ J_pts[NUM_JOINTS:][use]) * w[:, None, None]
                rows.append(J2.reshape(-1, 75))
                res.append(r2.reshape(-1))
                terms["e_2d"] = float(r2.ravel() @ r2.ravel())

        # E_prior's residual is the increment itself (zero at the start): W_PRIOR on the rotation diagonal
        # of H, W_TRANSLATION on the translation's.
        terms["e_prior"] = 0.0

        flex = self.flexion_rad(local_rotmat)
        bad = flex < 0.0
        terms["e_angle"] = float(W_ANGLE * np.sum(np.minimum(flex, 0.0) ** 2))
        if bad.any():
            parent_rot = G[[PARENTS[j] for j in self.hinge_joint[bad]]]
            axis = parent_rot[np.arange(bad.sum()), :, self.hinge_axis[bad]]            # flexion axes, camera frame
            Ja = np.zeros((int(bad.sum()), 75))
            for i, (j, s, u) in enumerate(zip(self.hinge_joint[bad], self.hinge_sign[bad], axis)):
                Ja[i, 3 * j:3 * j + 3] = s * u * np.sqrt(W_ANGLE)
            rows.append(Ja)
            res.append(flex[bad] * np.sqrt(W_ANGLE))

        if imu_bone_rotmat is not None and imu_ok is not None and imu_ok.any():
            b = self.imu_body[imu_ok]
            ro = roma.rotmat_to_rotvec(torch.from_numpy(G[b] @ imu_bone_rotmat[imu_ok].transpose(0, 2, 1))).numpy()
            ro = ro * np.sqrt(W_ORI)
            Jo = np.zeros((len(b), 3, 75))
            Jo[:, :, :3 * NUM_JOINTS] = (SELF_AND_UP[b][:, None, :, None] * np.eye(3)[None, :, None, :]).reshape(
                len(b), 3, 3 * NUM_JOINTS) * np.sqrt(W_ORI)
            rows.append(Jo.reshape(-1, 75))
            res.append(ro.reshape(-1))
            terms["e_ori"] = float(ro.ravel() @ ro.ravel())

        J = np.concatenate(rows)
        r = np.concatenate(res)
        H = J.T @ J + self.H_prior
        g = J.T @ r
        delta = -np.linalg.solve(H, g)
        dw = delta[:3 * NUM_JOINTS].reshape(NUM_JOINTS, 3)
        norms = np.linalg.norm(dw, axis=-1, keepdims=True)
        dw = dw * np.minimum(1.0, MAX_ROTATION_RAD / np.maximum(norms, 1e-12))
        dt = delta[3 * NUM_JOINTS:]
        dt = dt * min(1.0, MAX_TRANSLATION_M / max(float(np.linalg.norm(dt)), 1e-12))
        delta = np.concatenate([dw.reshape(-1), dt])
        before = float(r @ r)
        after = float(np.sum((r + J @ delta) ** 2))
        # Apply: body k turns by the composition of its own and its ancestors' increments (first order:
        # their sum), then locals from the new globals.
        E = roma.rotvec_to_rotmat(torch.from_numpy(SELF_AND_UP @ dw)).numpy()
        G2 = E @ G
        local = np.empty_like(local_rotmat)
        local[0] = G2[0]
        par = np.array(PARENTS[1:])
        local[1:] = G2[par].transpose(0, 2, 1) @ G2[1:]
        return OptimizationResult(local, root_pos_m + dt, before, after, terms)
