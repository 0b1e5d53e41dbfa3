"""RobustCap networks (issue 9 groundwork): features from observations, targets from ground truth,
network shapes and streaming, the fusion rule, a quick training run, checkpoints.

Data: short simulated sessions (procedural walks, default side-on scene, xsens + mediapipe) cut
into windows with the dataset reader's layout (`windows_from_recording`; one test checks it
against sim.datasets.reader on a shard written from the same recording)."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest
import roma
import torch

from estimator.robustcap import features as F
from estimator.robustcap.config import NETWORKS, RobustCapConfig
from estimator.robustcap.networks import (SHAPES, RobustCapNetworks, network_shapes, camera_to_root, fuse_joints, fusion_weight,
                                          root_to_camera, supporting_foot_velocity, translation_filter)
from estimator.robustcap.targets import fk_positions, window_targets
from estimator.rotations import quat_wxyz_to_matrix, sixd_to_matrix
from estimator.robustcap.training import LOSS_NAMES, Trainer, load_checkpoint, save_checkpoint
from sim.body.anatomy import NUM_IMUS, ROOT_IMU_INDEX
from sim.body.skeleton import Skeleton
from sim.capture.session import simulate
from sim.capture.spec import MotionSpec, SessionSpec
from sim.errors import ConfigError
from sim.frames import quat_to_axis_angle, quat_to_matrix, yaw_quat

WINDOW = 60


def _session(seed: int, imu: str = "xsens", seconds: int = 4):
    return simulate(SessionSpec(motion=MotionSpec(procedural=f"walk {seconds} s", seed=seed), imu=imu, seed=seed))


def _batch(windows):
    return torch.utils.data.default_collate(windows)


@pytest.fixture(scope="module")
def recordings():
    return [_session(1), _session(2)]


@pytest.fixture(scope="module")
def windows(recordings):
    return [w for rec in recordings for w in F.windows_from_recording(rec, WINDOW, stride=15)]


@pytest.fixture(scope="module")
def batch(windows):
    return _batch(windows)


def test_config_round_trip_and_bad_keys(tmp_path):
    for cfg in (RobustCapConfig.quick(), RobustCapConfig.default()):
        assert RobustCapConfig.from_dict(cfg.to_dict()) == cfg
        assert RobustCapConfig.load(cfg.save(tmp_path / "c.json")) == cfg
    with pytest.raises(ConfigError, match="p1_hiden: unknown key"):
        RobustCapConfig.from_dict({"p1_hiden": 3}, "x.json")
    with pytest.raises(ConfigError, match="dropout"):
        RobustCapConfig.from_dict({"dropout": 1.5})
    with pytest.raises(ConfigError, match="expected int"):
        RobustCapConfig.from_dict({"t3_hidden": "64"})


def test_imu_features_frames(recordings, batch):
    x = F.window_inputs(batch)
    B, W = batch["time_s"].shape
    assert x["x_r"].shape == (B, W, 72) and x["x_c"].shape == (B, W, 72)
    acc_r = x["x_r"][..., :18].reshape(B, W, NUM_IMUS, 3).double()
    rot_r = x["x_r"][..., 18:].reshape(B, W, NUM_IMUS, 3, 3).double()
    acc_c = x["x_c"][..., :18].reshape(B, W, NUM_IMUS, 3).double()
    rot_c = x["x_c"][..., 18:].reshape(B, W, NUM_IMUS, 3, 3).double()
    root = x["root_rot"].double()
    # The pelvis slot: its free acceleration in its own (bone) frame, and its tilt (no heading left).
    a_root = batch["imu_free_accel_mps2"][..., ROOT_IMU_INDEX, :].double()
    expect = torch.einsum("bwji,bwj->bwi", root, a_root) / 30.0
    assert torch.allclose(acc_r[..., ROOT_IMU_INDEX, :], expect, atol=1e-6)
    tilt = rot_r[..., ROOT_IMU_INDEX, :, :]
    assert tilt[..., 1, 0].abs().max() < 1e-6 and (tilt[..., 0, 0] > 0).all()  # body +X has no sideways part
    heading = torch.atan2(root[..., 1, 0], root[..., 0, 0])
    assert torch.allclose(tilt[..., 2, :], root[..., 2, :], atol=1e-6)  # a turn about vertical keeps row z
    assert heading.std() > 0.01  # the windows do turn: the check above is not on a constant heading
    # Leaves: x_c = C R_root x_r (rotations and accelerations), C the calibration.
    C = batch["imu_global_to_camera"].double()[:, None]
    M = C @ root
    leaves = [i for i in range(NUM_IMUS) if i != ROOT_IMU_INDEX]
    assert torch.allclose(rot_c[..., leaves, :, :], M[..., None, :, :] @ rot_r[..., leaves, :, :], atol=1e-5)
    assert torch.allclose(acc_c[..., leaves, :], torch.einsum("bwij,bwsj->bwsi", M, acc_r[..., leaves, :]), atol=1e-5)
    # A turn of the IMU global frame about vertical (with the calibration turned along) changes nothing.
    yaw = 1.1
    q = torch.as_tensor(yaw_quat(np.array(yaw)), dtype=torch.float64)
    Rz = torch.as_tensor(quat_to_matrix(yaw_quat(np.array(yaw))))
    turned = dict(batch)
    turned["imu_orientation"] = roma.quat_product(q[[1, 2, 3, 0]], batch["imu_orientation"].double()[..., [1, 2, 3, 0]])[..., [3, 0, 1, 2]]
    turned["imu_free_accel_mps2"] = batch["imu_free_accel_mps2"].double() @ Rz.T
    turned["imu_global_to_camera"] = batch["imu_global_to_camera"].double() @ Rz.T
    y = F.window_inputs(turned)
    assert (y["x_r"] - x["x_r"]).abs().max() < 1e-5 and (y["x_c"] - x["x_c"]).abs().max() < 1e-5
    assert (x["x_r"] - F.window_inputs({**batch, "imu_global_to_camera": turned["imu_global_to_camera"]})["x_r"]).abs().max() == 0


def test_root_frame_is_the_pelvis_through_the_nominal_mount(recordings):
    """With ideal sensors the pelvis estimate is the true pelvis orientation; with xsens it is off
    by the sensor's misalignment (the strap error the networks must absorb)."""
    for rec, bound in ((_session(3, imu="ideal", seconds=2), None), (recordings[0], "misalignment")):
        b = _batch(F.windows_from_recording(rec, WINDOW))
        G = torch.as_tensor(quat_to_matrix(np.asarray(rec.meta["imu_global_to_world"])))
        est = G @ F.window_inputs(b)["root_rot"].double()
        true = quat_wxyz_to_matrix(b["gt_root_quat"].double())
        err_deg = torch.rad2deg(roma.rotmat_geodesic_distance(est, true))
        if bound is None:
            assert err_deg.max() < 0.01  # measured 0.0005 (float32 windows)
        else:
            mis = np.degrees(np.linalg.norm(quat_to_axis_angle(np.asarray(rec.meta["imu_misalignment"]))[ROOT_IMU_INDEX]))
            assert abs(float(err_deg.median()) - mis) < 1.5  # measured 9.42 vs 9.54 deg


def test_keypoint_features():
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]])
    dist = np.array([-0.25, 0.08, 0.001, -0.002, 0.01])
    uv = rng.uniform([0, 0], [640, 480], (200, 2))
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, dist, criteria=(cv2.TERM_CRITERIA_COUNT, 10, 0)).reshape(-1, 2)
    mine = F.undistort_to_z1(torch.tensor(uv)[None], torch.tensor(K)[None], torch.tensor(dist)[None])[0].numpy()
    assert np.abs(mine - ref).max() < 1e-9
    # Hold: a 30 Hz camera at a 60 Hz IMU rate, frames arriving at t = 0, 2, 4, 10; hold 3 frames.
    W = 16
    arrived = torch.zeros(1, W, dtype=torch.bool)
    arrived[0, [0, 2, 4, 10]] = True
    kp = torch.zeros(1, W, 33, 2, dtype=torch.float64)
    conf = torch.zeros(1, W, 33, dtype=torch.float64)
    for t in (0, 2, 4, 10):
        kp[0, t] = torch.as_tensor(rng.uniform(100, 400, (33, 2)))
        conf[0, t] = torch.as_tensor(rng.uniform(0.5, 1.0, 33))
    conf[0, 2, :5] = 0.0  # landmarks the detector did not give
    Kt, dt = torch.tensor(K)[None], torch.zeros(1, 5, dtype=torch.float64)
    out = F.keypoint_features(arrived, kp, conf, Kt, dt, frames=3)
    source = [0, 0, 2, 2, 4, 4, 4, -1, -1, -1, 10, 10, 10, -1, -1, -1]
    for t, s in enumerate(source):
        if s < 0:
            assert out["conf"][0, t].abs().max() == 0 and out["kp_z1"][0, t].abs().max() == 0
            continue
        assert torch.equal(out["conf"][0, t], conf[0, s])
        z1 = (kp[0, s] - Kt[0, :2, 2]) / torch.diagonal(Kt[0])[:2]
        z1[conf[0, s] == 0] = 0.0
        assert torch.allclose(out["kp_z1"][0, t], z1)
        mid_hip = z1[F.HIPS].mean(dim=0)
        rel = (z1 - mid_hip) * (conf[0, s] > 0)[:, None]
        assert torch.allclose(out["kp_rel"][0, t], rel)
        assert torch.isclose(out["sigma"][0, t], conf[0, s].mean())
    assert F.hold_frames(60.0, 0.1) == 6 and F.hold_frames(30.0, 0.0) == 1


def test_streaming_keypoint_hold_equals_the_windowed_features(recordings):
    rec = recordings[0]
    b = _batch(F.windows_from_recording(rec, 90))
    frames = F.hold_frames(60.0, 0.1)
    win = F.keypoint_features(b["cam_arrived"], b["cam_keypoints_px"].double(), b["cam_confidence"].double(),
                              b["K"].double(), b["distortion"].double(), frames)
    cam = rec.observations().camera
    hold = F.KeypointHold(cam.intrinsics.K, cam.intrinsics.distortion, frames)
    for t in range(90):
        got = b["cam_arrived"][0, t]
        out = hold.step(b["cam_keypoints_px"][0, t].numpy() if got else None,
                        b["cam_confidence"][0, t].numpy() if got else None)
        for key in ("kp_z1", "kp_rel", "conf", "sigma"):
            assert torch.allclose(out[key][0], win[key][0, t], atol=1e-9), (t, key)


def test_keypoints_on_a_session_match_the_true_projections(recordings):
    """Z=1 keypoints of confident landmarks lie near the true landmarks' x/z, y/z in the camera."""
    rec = recordings[0]
    b = _batch(F.windows_from_recording(rec, len(rec["time_s"])))
    x = F.window_inputs(b)
    R = torch.as_tensor(np.asarray(rec.meta["camera"]["rotation_cam_to_world"]))
    c = torch.as_tensor(np.asarray(rec.meta["camera"]["position_m"]))
    lm = (torch.as_tensor(rec["gt_landmark_pos_m"]) - c) @ R  # T 33 3, camera frame
    true = lm[..., :2] / lm[..., 2:]
    seen = x["conf"][0] > 0.8
    err = (x["kp_z1"][0].double() - true).norm(dim=-1)[seen]
    assert seen.sum() > 1000 and err.median() < 0.02  # ~ 9 px at f = 457 px; measured ~0.007 (held frames included)
    assert (x["sigma"][0] > 0.5).float().mean() > 0.9


def test_targets_against_ground_truth(recordings, batch):
    y = window_targets(batch)
    B, W = batch["time_s"].shape
    assert y["joints_root"].shape == (B, W, 69) and y["rot6d"].shape == (B, W, 144)
    R = sixd_to_matrix(y["rot6d"].double().reshape(B, W, 24, 6))
    pos = fk_positions(R, y["bone_offsets_m"].double()[:, None])[..., 1:, :].reshape(B, W, 69)
    assert (pos - y["joints_root"].double()).abs().max() < 1e-3  # measured 1.2e-7 m
    # Offsets are the subject's skeleton (the default BodyShape here).
    assert (y["bone_offsets_m"].double() - torch.as_tensor(Skeleton().offsets_m)).abs().max() < 1e-3
    # The root frame is the true pelvis: its joints turned back into the world give the truth.
    root = quat_wxyz_to_matrix(batch["gt_root_quat"].double())
    world = torch.einsum("bwij,bwkj->bwki", root, y["joints_root"].double().reshape(B, W, 23, 3))
    truth = (batch["gt_joint_pos_m"] - batch["gt_joint_pos_m"][..., :1, :]).double()[..., 1:, :]
    assert (world - truth).abs().max() < 1e-5
    cam_R = batch["camera_rotation_cam_to_world"].double()[:, None]
    cam = torch.einsum("bwij,bwkj->bwki", cam_R, y["joints_cam"].double().reshape(B, W, 23, 3))
    assert (cam - truth).abs().max() < 1e-5
    p = (batch["gt_root_pos_m"].double() - batch["camera_position_m"].double()[:, None]) @ batch["camera_rotation_cam_to_world"].double()
    assert (y["root_pos_cam_m"].double() - p).abs().max() < 1e-5
    # Velocity in the root frame integrates to the displacement (trapezoid over the window).
    v_world = torch.einsum("bwij,bwj->bwi", root, y["root_vel_root_mps"].double())
    dt = torch.diff(batch["time_s"].double(), dim=1)[..., None]
    moved = (0.5 * (v_world[:, 1:] + v_world[:, :-1]) * dt).sum(dim=1)
    true_moved = (batch["gt_root_pos_m"][:, -1] - batch["gt_root_pos_m"][:, 0]).double()
    assert (moved - true_moved).norm(dim=-1).max() < 0.02 and true_moved.norm(dim=-1).max() > 0.5
    assert torch.equal(y["contact"].bool(), batch["gt_foot_contact"])


def test_fk_matches_the_kinematic_chain(batch):
    """P3's FK (any offsets, matrices) gives the project's differentiable chain's joints on its skeleton."""
    from sim.body.kinematic_chain import KinematicChain

    chain = KinematicChain()
    local = quat_wxyz_to_matrix(batch["gt_joint_local_quat"][:2, ::10].double()).reshape(-1, 24, 3, 3)
    root = quat_wxyz_to_matrix(batch["gt_root_quat"][:2, ::10].double()).reshape(-1, 3, 3)
    local = torch.cat([root[:, None], local[:, 1:]], dim=1)
    theirs = chain.forward_rotmat(local, torch.zeros(len(local), 3, dtype=torch.float64), list(chain.joint_frames))
    mine = fk_positions(local, torch.as_tensor(chain.skeleton.offsets_m), root=root)
    assert (mine - theirs).abs().max() < 1e-6


def test_network_shapes_and_streaming_equals_sequence(batch):
    cfg = RobustCapConfig.quick()
    torch.manual_seed(0)
    model = RobustCapNetworks(cfg).eval()
    B, W = 3, 20
    g = torch.Generator().manual_seed(1)
    for name in NETWORKS:
        n_in, n_out, n_init = network_shapes(cfg)[name]
        net = model.nets[name]
        x = torch.randn(B, W, n_in, generator=g)
        init = torch.randn(B, n_init, generator=g)
        with torch.no_grad():
            seq = net(x, init=init)
            state = net.initial_state(B, init)
            steps = []
            for t in range(W):
                y, state = net.step(x[:, t], state)
                steps.append(y)
        assert seq.shape == (B, W, n_out)
        assert (torch.stack(steps, dim=1) - seq).abs().max() < 1e-5, name
        assert state[0].shape == (cfg.layers, B, cfg.hidden(name))
        zero = net.initial_state(B)
        assert zero[0].abs().max() == 0
    counts = model.parameter_counts()
    assert set(counts) == set(NETWORKS) and all(c > 0 for c in counts.values())
    # Real inputs have the sizes the networks take.
    x = F.window_inputs(batch)
    assert x["x_r"].shape[-1] == SHAPES["p1"][0] and x["p2_in"].shape[-1] == SHAPES["p2"][0] == SHAPES["t3"][0]


def test_fusion_rule_and_translation():
    p1, p2 = torch.zeros(3, 69), torch.ones(3, 69)
    sigma = torch.tensor([0.6, 0.75, 0.9])
    fused = fuse_joints(sigma, p1, p2)
    assert torch.allclose(fused[:, 0], torch.tensor([0.0, 0.5, 1.0]))
    assert torch.allclose(fusion_weight(torch.tensor([0.7, 0.8])), torch.tensor([0.0, 1.0]))
    # camera <-> root frame round trip
    C = torch.as_tensor(roma.random_rotmat(2, generator=torch.Generator().manual_seed(0)))
    R = torch.as_tensor(roma.random_rotmat(10, generator=torch.Generator().manual_seed(1))).reshape(2, 5, 3, 3)
    j = torch.randn(2, 5, 69, generator=torch.Generator().manual_seed(2))
    assert torch.allclose(camera_to_root(root_to_camera(j, C, R), C, R), j, atol=1e-5)
    # supporting foot: a planted left foot moving back 1 cm/frame relative to the root -> root 0.6 m/s forward
    prev = torch.tensor([[[0.1, 0.1, -0.9], [0.0, -0.1, -0.9]]])
    now = prev + torch.tensor([[[-0.01, 0.0, 0.0], [0.02, 0.0, 0.0]]])
    v_t2 = torch.tensor([[9.0, 9.0, 9.0]])
    v = supporting_foot_velocity(prev, now, torch.tensor([[0.9, 0.2]]), v_t2, 1 / 60)
    assert torch.allclose(v, torch.tensor([[0.6, 0.0, 0.0]]), atol=1e-5)
    assert torch.equal(supporting_foot_velocity(prev, now, torch.tensor([[0.6, 0.5]]), v_t2, 1 / 60), v_t2)
    t = translation_filter(torch.zeros(1, 3), torch.ones(1, 3), torch.full((1, 3), 10.0), torch.tensor([0.8]), 0.5)
    a = 0.05 * 0.8
    assert torch.allclose(t, torch.full((1, 3), (1 - a) * 0.5 + a * 10.0))


def test_occlusion_augmentation_zeroes_whole_segments():
    g = torch.Generator().manual_seed(0)
    conf = torch.rand(64, 10, 33, generator=g) + 0.1
    kp = torch.rand(64, 10, 33, 2, generator=g)
    rel, z1, c = F.occlude_segments(kp, kp, conf, 0.3, torch.Generator().manual_seed(1))
    gone = c == 0
    for idx in F.SEGMENTS.values():
        seg = gone[:, :, idx]
        assert torch.equal(seg.all(dim=(1, 2)), seg.any(dim=(1, 2)))  # a segment goes whole, for the window
    frac = gone[:, 0].float().mean()
    assert 0.15 < frac < 0.45  # measured about 0.3 at p = 0.3
    assert torch.equal(z1[gone], torch.zeros_like(z1[gone])) and torch.equal(c[~gone], conf[~gone])
    assert sorted(i for idx in F.SEGMENTS.values() for i in idx) == list(range(33))


def _quick_run(windows, steps: int):
    cfg = RobustCapConfig.quick()
    trainer = Trainer(cfg)
    whole = _batch(windows)
    before = trainer.evaluate([whole])
    g = torch.Generator().manual_seed(0)

    def batches():
        while True:
            idx = torch.randperm(len(windows), generator=g)[:cfg.batch_size].tolist()
            yield _batch([windows[i] for i in idx])

    trainer.fit(batches(), steps, progress=False)
    return trainer, before, trainer.evaluate([whole])


def test_quick_training_reduces_every_loss(windows):
    trainer, before, after = _quick_run(windows, 50)
    ratio = {k: after[k] / before[k] for k in LOSS_NAMES}
    # Measured after 50 steps on these two walks (config seeds 0, 1, 2): p1 0.03, p2 0.03, p3_rot 0.69-0.70,
    # p3_fk 0.02-0.05, t1 0.68-0.87, t2 0.07-0.14, t3 0.01 of the initial loss (seed 0 below); asserted:
    # at least half of each drop measured with seed 0.
    measured = {"p1": 0.03, "p2": 0.03, "p3_rot": 0.69, "p3_fk": 0.05, "t1": 0.87, "t2": 0.08, "t3": 0.013}
    for k, m in measured.items():
        assert ratio[k] < 1.0 - 0.5 * (1.0 - m), (k, ratio[k])
    assert trainer.steps == 50


def test_best_validation_weights_and_checkpoint_round_trip(tmp_path, windows):
    trainer = Trainer(RobustCapConfig.quick())
    val = [_batch(windows[-4:])]
    log = trainer.fit(itertools.cycle([_batch(windows[:8])]), 6, val_batches=val, val_every=2, progress=False)
    assert [e["step"] for e in log] == [2, 4, 6]
    final = trainer.evaluate(val)
    for name in ("p1", "p2", "t1", "t2", "t3"):  # P3's loss also depends on P1/P2's weights
        assert final[name] == pytest.approx(min(e["val"][name] for e in log), rel=1e-6)
    model = trainer.model.eval()
    path = save_checkpoint(tmp_path / "w.pt", model, {"seed": 0, "dataset_manifest": None, "note": "test"})
    loaded, manifest = load_checkpoint(path)
    assert manifest["note"] == "test" and loaded.config == model.config
    b = _batch(windows[:2])
    x = F.window_inputs(b, t3_geometry=model.config.t3_geometry)
    with torch.no_grad():
        for name, inp in (("p1", x["x_r"]), ("p2", x["p2_in"]), ("t3", x["t3_in"])):
            assert torch.equal(model.nets[name](inp), loaded.nets[name](inp))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="bad.pt"):
        load_checkpoint(tmp_path / "bad.pt")
    with pytest.raises(ConfigError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")


def test_windows_match_the_dataset_reader(tmp_path, recordings):
    from sim.datasets.reader import WindowDataset
    from sim.datasets.shards import session_arrays, session_info, write_shard

    rec = recordings[1]
    path = tmp_path / "train-00000.npz"
    write_shard(path, [(session_info(rec.meta["spec"], rec, "train", 0, "procedural:walk:2"), session_arrays(rec))])
    ds = WindowDataset(path, split="train", window_frames=WINDOW, stride=30)
    mine = F.windows_from_recording(rec, WINDOW, stride=30)
    assert len(ds) == len(mine)
    for a, b in ((ds[k], mine[k]) for k in (0, len(mine) - 1)):
        for key in b:
            assert key in a, key
            assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key
    with pytest.raises(ConfigError, match="window_frames"):
        F.windows_from_recording(rec, 10**6)
