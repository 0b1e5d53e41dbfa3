import numpy as np
import pytest

from sim.errors import ConfigError
from sim.frames import quat_conjugate, quat_multiply, quat_rotate, quat_to_axis_angle
from sim.body.kinematics import foot_contacts, foot_skate_m, forward_kinematics
from sim.motions.procedural.library import clip_names, make_clip, parse_sequence, parse_sequence_items, sequence
from sim.body.skeleton import JOINT_INDEX, BodyShape, joint_angles_deg, range_violations_deg

GRAVITY = 9.81


def _fk(m):
    return forward_kinematics(m.skeleton, m.root_pos_m, m.local_quats)


def _gait_metrics(m):
    g, p = _fk(m)
    contact = foot_contacts(m.skeleton, g, p, m.fps)
    strikes = np.flatnonzero(np.diff(contact[:, 0].astype(int)) == 1)
    a, b = strikes[1], strikes[-2]  # whole strides, away from starting and stopping
    mid = slice(a, b)
    speed = np.linalg.norm(m.root_pos_m[b, :2] - m.root_pos_m[a, :2]) / ((b - a) / m.fps)
    cadence = 2 * (len(strikes) - 3) / ((b - a) / m.fps)
    return g, p, mid, speed, cadence


@pytest.mark.parametrize("name", clip_names())
def test_every_clip_stays_in_joint_ranges_and_feet_do_not_skate(name):
    for seed in range(4):  # subjects of random size and proportions
        m = make_clip(name, seed=seed, shape=BodyShape.sample(np.random.default_rng(100 + seed)))
        assert range_violations_deg(m.local_quats, tolerance_deg=0.5) == {}
        g, p = _fk(m)
        skate = foot_skate_m(m.skeleton, g, p, m.fps)
        assert skate.max(initial=0.0) < 0.01, f"{name}: foot skate {skate.max():.3f} m"
        assert m.lowest_sole_height_m().min() > -0.003  # no foot through the floor


@pytest.mark.parametrize("seed", range(4))
def test_walk_has_human_gait_parameters(seed):
    m = make_clip("walk", seed=seed, duration_s=8.0)
    g, p, mid, speed, cadence = _gait_metrics(m)
    assert 1.0 <= speed <= 1.6
    assert 1.6 <= cadence <= 2.1
    knee = joint_angles_deg(m.local_quats)["l_knee"][:, 0]
    assert 50.0 <= knee[mid].max() <= 80.0  # swing flexion, about 60 deg
    # Arms swing against the legs: the left hand is forward when the right foot is forward.
    fwd = quat_rotate(g[:, 0], [1.0, 0.0, 0.0])
    hand = np.sum((p[:, JOINT_INDEX["l_wrist"]] - p[:, 0]) * fwd, axis=1)
    foot = np.sum((p[:, JOINT_INDEX["r_ankle"]] - p[:, JOINT_INDEX["l_ankle"]]) * fwd, axis=1)
    assert np.corrcoef(hand[mid], foot[mid])[0, 1] > 0.7


def test_walk_parameters_are_honoured_and_seeds_vary_the_style():
    m = make_clip("walk", seed=0, duration_s=8.0, speed_mps=1.2, step_length_m=0.65)
    _, _, _, speed, cadence = _gait_metrics(m)
    assert speed == pytest.approx(1.2, rel=0.05)
    assert cadence == pytest.approx(1.2 / 0.65, rel=0.05)
    a, b = make_clip("walk", seed=1), make_clip("walk", seed=2)
    assert not np.allclose(a.local_quats[: min(a.num_frames, b.num_frames)],
                           b.local_quats[: min(a.num_frames, b.num_frames)])
    np.testing.assert_array_equal(make_clip("walk", seed=1).local_quats, a.local_quats)


def test_turning_and_curved_and_backward_walks_go_where_asked():
    turn = make_clip("walk", seed=0, duration_s=8.0, turn_rate_dps=20.0)
    heading = np.unwrap(np.arctan2(*quat_rotate(turn.local_quats[:, 0], [1.0, 0, 0])[:, 1::-1].T))
    assert np.degrees(heading[-1] - heading[0]) > 60
    back = make_clip("walk_backward", seed=0)
    fwd = quat_rotate(back.local_quats[:, 0], [1.0, 0, 0])
    vel = np.gradient(back.root_pos_m, 1 / back.fps, axis=0)
    assert np.mean(np.sum(vel[:, :2] * fwd[:, :2], axis=1)) < -0.3
    side = make_clip("side_step", seed=0, direction="left")
    left = quat_rotate(side.local_quats[:, 0], [0, 1.0, 0])
    vel = np.gradient(side.root_pos_m, 1 / side.fps, axis=0)
    assert np.mean(np.sum(vel[:, :2] * left[:, :2], axis=1)) > 0.15


def test_running_has_flight_phases_and_jogging_is_faster_than_walking():
    for name in ("jog", "run"):
        m = make_clip(name, seed=0)
        g, p = _fk(m)
        contact = foot_contacts(m.skeleton, g, p, m.fps)
        steady = slice(m.num_frames // 3, 2 * m.num_frames // 3)
        assert (~contact[steady].any(axis=1)).mean() > 0.05, name  # both feet off the ground
        assert np.linalg.norm(np.diff(m.root_pos_m[steady, :2], axis=0), axis=1).mean() * m.fps > 2.0


def test_sitting_is_at_chair_height():
    m = make_clip("sit_still", seed=0)
    assert 0.45 <= np.median(m.root_pos_m[:, 2]) <= 0.55
    hip = joint_angles_deg(m.local_quats)["l_hip"][:, 0]
    assert -110 < np.median(hip) < -75  # thighs about level


def test_jump_flight_is_ballistic():
    m = make_clip("jump", seed=0, height_m=0.3)
    # The toes peel off over the last ~30 ms of the push (the feet leave as a smooth pulse), so
    # the flight is where both feet are well clear of the floor.
    idx = np.flatnonzero(m.lowest_sole_height_m() > 0.05)
    inner = idx[1:-1]
    assert inner.size > 20
    z = m.root_pos_m[:, 2]
    acc = (z[inner + 1] - 2 * z[inner] + z[inner - 1]) * m.fps**2
    np.testing.assert_allclose(acc, -GRAVITY, atol=0.05)
    assert z.max() - z[inner[0] - 1] == pytest.approx(0.3, abs=0.03)


def test_sequence_chains_clips_without_seams():
    m = sequence("walk 4 s, sit down, sit still 10 s, stand up, walk off", seed=7)
    assert m.duration_s > 20
    d = quat_multiply(quat_conjugate(m.local_quats[:-1]), m.local_quats[1:])
    step_deg = 2 * np.degrees(np.arccos(np.clip(np.abs(d[..., 0]), 0, 1)))
    assert step_deg.max() < 22.0  # no joint jumps between frames, seams included (measured 8.9-11.1)
    # nor kinks: the per-frame rotation changes smoothly across seams (measured 3.6-4.6 deg/frame^2)
    assert np.degrees(np.linalg.norm(np.diff(quat_to_axis_angle(d), axis=0), axis=-1)).max() < 9.0
    assert np.linalg.norm(np.diff(m.root_pos_m, axis=0), axis=1).max() * m.fps < 2.0
    g, p = _fk(m)
    assert foot_skate_m(m.skeleton, g, p, m.fps).max() < 0.01
    assert [n for n, _ in parse_sequence("walk 4 s, sit down, sit still 10 s, stand up, walk off")] == [
        "walk", "sit_down", "sit_still", "stand_up", "walk"]


@pytest.mark.parametrize("spec,match", [
    ("walk 4 s, sit still 3 s", "starts seated"),
    ("moonwalk", "unknown clip"),
    ("", "names no clips"),
])
def test_bad_sequences_are_rejected(spec, match):
    with pytest.raises(ConfigError, match=match):
        sequence(spec)


@pytest.mark.parametrize("kw,match", [
    (dict(speed_mps=9.0), "speed"),
    (dict(step_length_m=0.05), "step_length"),
    (dict(speed_mps=1.5, step_length_m=0.3), "steps/s"),
    (dict(speed_mps=1.5, step_length_m=1.2), "too long for walking"),
    (dict(color="red"), "no parameter"),
    (dict(duration_s=-1.0), "duration"),
])
def test_bad_clip_parameters_are_rejected(kw, match):
    with pytest.raises(ConfigError, match=match):
        make_clip("walk", **kw)


def test_sequence_items_carry_clip_parameters():
    text = "walk 4 s (speed_mps=1.6, turn_rate_dps=-20), side step 3 s (direction=right), sit down"
    assert parse_sequence_items(text) == [("walk", 4.0, {"speed_mps": 1.6, "turn_rate_dps": -20.0}),
                                          ("side_step", 3.0, {"direction": "right"}), ("sit_down", None, {})]
    assert parse_sequence(text) == [("walk", 4.0), ("side_step", 3.0), ("sit_down", None)]  # pairs, as before
    slow, fast = sequence("walk 5 s (speed_mps=0.9)", seed=2), sequence("walk 5 s (speed_mps=1.6)", seed=2)
    travel = [float(np.linalg.norm(m.root_pos_m[-1, :2] - m.root_pos_m[0, :2])) for m in (slow, fast)]
    assert travel[1] > 1.4 * travel[0]  # the parameter reaches the clip (same seed, same length)
    assert fast.source["params"] == [{"speed_mps": 1.6}]
    assert np.array_equal(fast.local_quats, sequence([("walk", 5.0, {"speed_mps": 1.6})], seed=2).local_quats)
    assert "params" not in sequence("walk 2 s", seed=2).source  # sequences without parameters: as before


@pytest.mark.parametrize("text,match", [
    ("walk 4 s (colour=red)", r"no parameter colour; it accepts: speed_mps, step_length_m, turn_rate_dps"),
    ("idle 2 s (speed_mps=1)", "it accepts: none"),
    ("walk 4 s (speed_mps)", "not name=value"),
    ("walk 4 s (speed_mps=1, speed_mps=2)", "given twice"),
    ("walk 4 s (speed_mps=1.2", r"'\(' without '\)'"),
    ("walk (speed_mps=1.2) 4 s", "parameters go last"),
    ("walk 4 s (speed_mps=fast)", "must be a finite number"),
])
def test_bad_sequence_parameters_are_rejected(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_sequence_items(text)
