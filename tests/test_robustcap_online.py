"""The online RobustCap estimator (issue 9) on --quick weights (estimator.robustcap.quick: the Trainer
on two short simulated walks, made once per module): the contract check, each registered variant's
behaviour, the two feedbacks, the one-step optimisation and the weight loading errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from estimator import check_estimator, make
from estimator.check import check_sessions
from estimator.robustcap import ESTIMATORS, RobustCapEstimator
from estimator.robustcap.online import WEIGHTS_ENV, load_networks
from estimator.robustcap.optimize import PoseOptimizer, fk_matrices
from estimator.robustcap.quick import quick_networks
from estimator.robustcap.training import save_checkpoint
from sim.body.kinematic_chain import KinematicChain
from sim.body.skeleton import JOINT_INDEX, Skeleton
from sim.errors import ConfigError
from sim.frames import quat_to_matrix

VARIANT_OF = {name: variant for name, (_, variant, _) in ESTIMATORS.items()}


@pytest.fixture(scope="module")
def nets():
    # the variants' own weights only need to run here: 10 training steps (the full quick run is 50)
    return {"robustcap": quick_networks("robustcap"), "vision_only": quick_networks("vision_only", 10),
            "no_dual_coordinate": quick_networks("no_dual_coordinate", 10)}


def _make(name, nets):
    return make(name, weights=nets[VARIANT_OF[name]])


def _run(est, session, steps=None):
    est.reset(session.rig)
    return [est.step(imu, f) for imu, f in (steps or session.steps)]


def test_robustcap_passes_the_contract_check_on_quick_weights(nets):
    check_estimator(lambda: make("robustcap", weights=nets["robustcap"]))


@pytest.mark.parametrize("name", [n for n in ESTIMATORS if n != "robustcap"])
def test_each_variant_runs_with_its_own_parts(name, nets):
    _, xsens = check_sessions()
    out = _run(_make(name, nets), xsens, xsens.steps[:100])  # 1.7 s: 50 camera frames
    d = [e.diagnostics for e in out]
    arrays = np.concatenate([np.concatenate([e.local_quat.ravel(), e.joint_pos_cam_m.ravel()]) for e in out])
    assert np.isfinite(arrays).all()
    sigma = np.array([x.sigma for x in d])
    if name == "imu_only":
        assert (sigma == 0).all() and not any(x.camera_used or x.branch_weight_vision for x in d)
    else:
        assert sigma.max() > 0.5 and any(x.camera_used for x in d)
    if name == "vision_only":
        assert all(x.branch_weight_vision == 1.0 and (x.contact_prob == 0.5).all() for x in d)
    if name in ("no_feedback_p1", "imu_only", "vision_only"):
        assert not any(x.feedback_p1 for x in d)
    if name in ("no_feedback_t3", "imu_only", "vision_only"):
        assert not any(x.feedback_t3 for x in d)
    optimised = ["energy_before" in x.extra for x in d]
    expected = name not in ("no_optimization", "imu_only", "vision_only")
    assert all(optimised) == expected and any(optimised) == expected


def test_t3_is_fed_the_projected_pose_while_unseen(nets):
    """No frames for 1 s: T3 gets the landmarks of this step's pose projected on Z=1 (checked against the
    hinge chain's landmark sites, an independent FK), with the confidences last seen."""
    _, xsens = check_sessions()
    steps = list(xsens.steps)
    lo, hi = 60, 120
    steps[lo:hi] = [(imu, None) for imu, _ in steps[lo:hi]]
    est = make("no_optimization", weights=nets["robustcap"])
    est.reset(xsens.rig)
    chain = KinematicChain(Skeleton())
    fed = []
    for k, (imu, f) in enumerate(steps):
        e = est.step(imu, f)
        fed.append(e.diagnostics.feedback_t3)
        if e.diagnostics.feedback_t3 and k in (lo + 10, hi - 1):
            lm = chain.forward_rotmat(torch.tensor(quat_to_matrix(e.local_quat))[None], torch.tensor(e.root_pos_cam_m)[None],
                                      chain.landmark_frames)[0].numpy()
            kp, conf = est.t3_input
            K = xsens.rig.camera.K
            uv = lm[:, :2] / lm[:, 2:] * np.diag(K)[:2] + K[:2, 2]
            inside = (uv >= 0).all(-1) & (uv <= [xsens.rig.camera.width, xsens.rig.camera.height]).all(-1)
            assert inside.sum() > 20
            # sigma 0: t = t_{k-1} + v dt exactly; landmarks outside the image are given as absent
            np.testing.assert_allclose(kp[inside], (lm[:, :2] / lm[:, 2:])[inside], atol=1e-6)
            assert ((conf[inside] > 0.3) & (conf[inside] <= 1)).all() and (conf[~inside] == 0).all()
    fed = np.array(fed)
    hold = 6  # keypoint_hold_s 0.1 s at 60 Hz: the last frame's keypoints stand this long
    assert fed[lo + hold:hi].all() and fed[lo + hold:hi].sum() > 40
    assert not fed[30:lo].any()  # seen (sigma >= 0.7 on this walk): real keypoints


def test_p1_feedback_fires_when_confident_branches_disagree_with_a_cooldown(nets):
    _, ideal = check_sessions()  # the MediaPipe-like detector's session: sigma >= 0.8 on 83 % of steps (side-on)
    est = make("robustcap", weights=nets["robustcap"])
    est.p1_feedback_disagreement_m = 0.0  # quick weights' branches agree within 4 cm: force the disagreement test
    est.reset(ideal.rig)
    times, states = [], []
    for imu, f in ideal.steps:
        e = est.step(imu, f)
        if e.diagnostics.feedback_p1:
            times.append(e.time_s)
            states.append(est.states["p1"][0].clone())
    assert len(times) >= 2 and np.diff(times).min() >= est.p1_feedback_cooldown_s - 1e-9
    assert times[0] >= ideal.steps[est.p1_feedback_frames - 1][0].time_s
    first = next(k for k, (imu, _) in enumerate(ideal.steps) if imu.time_s == times[0])
    est2 = make("robustcap", weights=nets["robustcap"])
    est2.p1_feedback_disagreement_m = 1.0  # never disagree that much: never fires
    assert not any(e.diagnostics.feedback_p1 for e in _run(est2, ideal, ideal.steps[:first + 1]))
    # The re-initialised state is P1's init network on P2's joints, not the state P1 would have reached.
    assert not torch.equal(states[0], est2.states["p1"][0])


def _perturbed_pose_problem():
    """A pose facing the camera 4 m away and a perturbed start (every body turned by about 8 deg,
    the right knee bent backwards, the translation 8.7 cm off), with its true keypoints, joints and
    IMU bone orientations; `errors(local, t)`: (mean Z=1 reprojection error, mean joint error (m),
    the right knee's flexion (rad))."""
    rng = np.random.default_rng(0)
    skel = Skeleton()
    opt = PoseOptimizer(skel)
    true_local = np.tile(np.eye(3), (24, 1, 1))
    true_local[0] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # facing the camera
    true_local[JOINT_INDEX["l_knee"]] = quat_to_matrix(np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0]))  # bent 34 deg
    t_true = np.array([0.2, -0.1, 4.0])
    G, P = fk_matrices(true_local, skel.offsets_m)
    joints = P + t_true
    lm = P[opt.lm_body] + np.einsum("kij,kj->ki", G[opt.lm_body], opt.lm_pos) + t_true
    kp = lm[:, :2] / lm[:, 2:]
    noisy = true_local.copy()
    from scipy.spatial.transform import Rotation
    noisy[1:] = Rotation.from_rotvec(rng.normal(0, 0.08, (23, 3))).as_matrix() @ true_local[1:]
    noisy[JOINT_INDEX["r_knee"]] = quat_to_matrix(np.array([np.cos(-0.1), 0.0, np.sin(-0.1), 0.0]))  # hyperextended
    t0 = t_true + np.array([0.05, 0.05, -0.05])

    def errors(local, t):
        g, p = fk_matrices(local, skel.offsets_m)
        m = p[opt.lm_body] + np.einsum("kij,kj->ki", g[opt.lm_body], opt.lm_pos) + t
        return (np.abs(m[:, :2] / m[:, 2:] - kp).mean(), np.linalg.norm(p + t - joints, axis=-1).mean(),
                opt.flexion_rad(local)[1])

    return skel, (noisy, t0, joints, kp, np.ones(33), G[opt.imu_body], np.ones(6, bool)), t_true, errors


def test_one_gauss_newton_step_reduces_every_error():
    """Without the translation prior, one step towards true keypoints, joints and IMU orientations
    shrinks the reprojection and 3D errors and straightens the backward knee."""
    skel, problem, _, errors = _perturbed_pose_problem()
    res = PoseOptimizer(skel, translation_weight=0.0).step(*problem)
    before, after = errors(*problem[:2]), errors(res.local_rotmat, res.root_pos_m)
    # Measured with E_prior 30 (a strong pull to the network pose): the backward knee -0.20 -> -0.13
    # rad, the 2D and 3D errors to 0.41x and 0.46x, the model energy to 0.35x.
    assert before[2] < -0.15 and after[2] > 0.8 * before[2]  # the bending prior straightens the backward knee
    assert after[0] < 0.7 * before[0] and after[1] < 0.7 * before[1], (before, after)
    assert res.energy_model < 0.6 * res.energy_before


def test_a_translation_prior_leaves_the_filter_a_say_in_depth():
    """With a translation prior of 3 per m^2 (docs/ESTIMATORS.md, "Optimisation": studied, not the
    default) the step still moves the translation most of the way across the view, but only a part
    of the way in depth (where the keypoints constrain it weakly), and the pose improves as much as
    without the prior."""
    skel, problem, t_true, errors = _perturbed_pose_problem()
    free = PoseOptimizer(skel, translation_weight=0.0).step(*problem)
    damped = PoseOptimizer(skel, translation_weight=3.0).step(*problem)
    t0 = problem[1]
    d_free, d_damped = free.root_pos_m - t0, damped.root_pos_m - t0
    lateral = np.linalg.norm(d_damped[:2]) / np.linalg.norm(d_free[:2])
    depth = d_damped[2] / d_free[2]
    assert 0.8 < lateral < 0.97, lateral  # measured 0.91
    assert 0.1 < depth < 0.4, depth       # measured 0.19
    assert np.linalg.norm(damped.root_pos_m - t_true) < np.linalg.norm(t0 - t_true)
    assert errors(damped.local_rotmat, damped.root_pos_m)[2] > 0.8 * errors(*problem[:2])[2]


def test_translation_from_keypoints_recovers_a_known_position():
    """The start's fit (a PnP with the pose given): exact keypoints of a pose 4 m away, started 2 m
    off in depth and 0.5 m across, give the position back; too few confident landmarks give None."""
    from estimator.robustcap.optimize import translation_from_keypoints

    skel, (noisy, t0, joints, kp, conf, *_), t_true, _ = _perturbed_pose_problem()
    opt = PoseOptimizer(skel)
    true_local = np.tile(np.eye(3), (24, 1, 1))
    true_local[0] = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    true_local[JOINT_INDEX["l_knee"]] = quat_to_matrix(np.array([np.cos(0.3), 0.0, np.sin(0.3), 0.0]))
    G, P = fk_matrices(true_local, skel.offsets_m)
    rel = P[opt.lm_body] + np.einsum("kij,kj->ki", G[opt.lm_body], opt.lm_pos)
    t = translation_from_keypoints(rel, kp, conf, t_true + np.array([0.5, 0.0, 2.0]))
    assert np.abs(t - t_true).max() < 1e-4, t
    few = np.zeros(33)
    few[:3] = 1.0
    assert translation_from_keypoints(rel, kp, few, t_true) is None


def test_t3_starts_at_the_first_sight_and_restarts_on_reentry_only_with_its_feedback(nets):
    """T3 starts from the keypoint fit once, at the first step the person is seen; after 1 s without
    camera frames it restarts on re-entry when feedback_t3 is on, and not when it is off."""
    _, xsens = check_sessions()
    steps = list(xsens.steps)
    gap = range(60, 120)  # 1 s at 60 Hz: no camera frame arrives
    steps = [(imu, None if k in gap else frame) for k, (imu, frame) in enumerate(steps)]
    for feedback, reentries in ((True, 1), (False, 0)):
        est = make("robustcap", weights=nets["robustcap"]) if feedback else make("no_feedback_t3", weights=nets["robustcap"])
        out = _run(est, xsens, steps)
        start = [k for k, e in enumerate(out) if e.diagnostics.extra["t3_start"]]
        again = [k for k, e in enumerate(out) if e.diagnostics.extra["t3_reentry_restart"]]
        first_seen = next(k for k, e in enumerate(out) if e.diagnostics.camera_used)
        assert len(start) == 1 and first_seen <= start[0] < first_seen + 10, (start, first_seen)
        assert len(again) == reentries and all(120 <= k < 130 for k in again), again


def test_weights_errors(tmp_path, monkeypatch, nets):
    monkeypatch.setenv(WEIGHTS_ENV, str(tmp_path))
    with pytest.raises(ConfigError, match=r"vision_only.pt': no such file; train them with .*scripts/train.py --variant vision_only"):
        make("vision_only")
    path = save_checkpoint(tmp_path / "robustcap.pt", nets["robustcap"])
    assert isinstance(make("robustcap"), RobustCapEstimator) and load_networks(path).config == nets["robustcap"].config
    with pytest.raises(ConfigError, match="needs 'no_dual_coordinate' weights"):
        make("no_dual_coordinate", weights=path)
    with pytest.raises(ConfigError, match="needs 'vision_only' weights"):
        make("vision_only", weights=nets["robustcap"])
    with pytest.raises(ConfigError, match="visual_uses_imu=False"):
        RobustCapEstimator(nets["robustcap"], mode="vision_only")
    with pytest.raises(ConfigError, match="needs a camera"):
        make("robustcap", weights=nets["robustcap"]).reset(dataclasses.replace(check_sessions()[0].rig, camera=None))


def test_a_non_finite_network_output_holds_the_last_good_estimate(nets):
    """Inputs are cleaned before the networks; should an output still be non-finite (here: P3's
    output layer poisoned with NaN after 30 steps), the last good estimate is returned, flagged."""
    import copy

    _, xsens = check_sessions()
    model = copy.deepcopy(nets["robustcap"])
    est = make("robustcap", weights=model)
    est.reset(xsens.rig)
    good = [est.step(imu, f) for imu, f in xsens.steps[:30]]
    with torch.no_grad():
        model.nets["p3"].out.bias[:] = float("nan")
    held = [est.step(imu, f) for imu, f in xsens.steps[30:40]]
    for e in held:
        assert e.diagnostics.extra["held_output"] and np.isfinite(e.joint_pos_cam_m).all()
        np.testing.assert_array_equal(e.joint_pos_cam_m, good[-1].joint_pos_cam_m)
        assert e.time_s > good[-1].time_s
    assert not any(e.diagnostics.extra["held_output"] for e in good)
