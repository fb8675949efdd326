"""The paper's synthetic task (Fig. 4): geometry, labels, truth, noise conditions, video frames, writing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tscdl_bayes.data.synthetic import TARGETS, render_frame, simulate_path, synthesize, to_pixel
from tscdl_bayes.errors import InputError

BLUE = np.array([0, 0, 255])
YELLOW = np.array([255, 255, 0])
WHITE = np.array([255, 255, 255])


def _reach_frames(dist: float) -> int:
    """Frames a reach adds after its start frame: ceil(dist) steps (the last one lands) + 1 dwell."""
    return math.ceil(dist - 1e-12) + 1


# -- the noise-free task, by hand ------------------------------------------------------------------------------
def test_noise_free_lengths_and_truth_by_hand():
    # Reach lengths: |(3,10)-(1,1)| = sqrt(85) = 9.22 -> 10 steps; |(5,2)-(3,10)| = sqrt(68) = 8.25 -> 9;
    # |(7,9)-(5,2)| = sqrt(53) = 7.28 -> 8; |(10,1)-(7,9)| = sqrt(73) = 8.54 -> 9. Each reach adds its steps + 1 dwell.
    # Frames: start 1 + (11 + 10 + 9 + 10) + hold 4 = 45. Last frame of each reach (the dwell on targets 2-4):
    # 0 + 11 = 11, 11 + 10 = 21, 21 + 9 = 30; the last reach ends on its landing frame 30 + 9 = 39 (its dwell at 40
    # is the first frame of the hold).
    task = synthesize()
    assert len(task.demos) == 5
    assert task.demos.ids == ["demo01", "demo02", "demo03", "demo04", "demo05"]
    for d in task.demos:
        assert d.n_frames == 45
        assert d.columns == ("x", "y")
        assert d.rate_hz == 10.0
        np.testing.assert_array_equal(task.truth[d.id], [11, 21, 30, 39])
    expected = [_reach_frames(np.linalg.norm(TARGETS[k + 1] - TARGETS[k])) for k in range(4)]
    assert expected == [11, 10, 9, 10]
    assert task.videos is None


def test_first_reach_positions_by_hand():
    # Step k (1..9) of reach 1 is (1,1) + k * (2,9)/sqrt(85); step 10 lands on (3,10); frame 11 dwells there.
    pos = synthesize(1).demos[0].kinematics
    u = np.array([2.0, 9.0]) / math.sqrt(85)
    for k in range(10):
        np.testing.assert_allclose(pos[k], np.array([1.0, 1.0]) + k * u, atol=1e-12)
    np.testing.assert_array_equal(pos[10], [3.0, 10.0])
    np.testing.assert_array_equal(pos[11], [3.0, 10.0])
    # frame 12 is the first step of reach 2, towards (5, 2)
    np.testing.assert_allclose(pos[12], np.array([3.0, 10.0]) + np.array([2.0, -8.0]) / math.sqrt(68), atol=1e-12)


def test_labels_consistent_with_truth():
    task = synthesize(3, target_noise=True, control_noise=0.25, seed=4)
    for d in task.demos:
        truth = task.truth[d.id]
        assert len(truth) == 4
        # labels are the segment index, in order, 1..4 then 5 for the hold
        seg = d.labels.astype(int)
        assert seg[0] == 1 and seg[-1] == 5
        assert np.all(np.diff(seg) >= 0) and set(seg) == {1, 2, 3, 4, 5}
        # the true transitions are exactly the label boundaries, i.e. the last frame of segments 1..4
        np.testing.assert_array_equal(d.label_boundaries(), truth)
        for k, t in enumerate(truth, start=1):
            assert d.labels[t] == str(k) and d.labels[t + 1] == str(k + 1)
        assert d.n_frames - 1 - truth[-1] == 5  # the final dwell + the 4-frame hold
        # transitions 1-3 are the dwell (robot on target k+1 at the landing and the dwell frames, then moving);
        # transition 4 is the landing on target 5 (then still for good)
        pos = task.positions[d.id]
        for k, t in enumerate(truth, start=1):
            np.testing.assert_array_equal(pos[t], task.targets[d.id][k])
            if k < 4:
                np.testing.assert_array_equal(pos[t - 1], task.targets[d.id][k])
                assert np.linalg.norm(pos[t + 1] - pos[t]) > 0  # the next reach starts moving
                assert np.linalg.norm(pos[t - 2] - pos[t]) > 0  # before landing it was elsewhere
            else:
                assert np.linalg.norm(pos[t - 1] - pos[t]) > 0  # t is the landing
                np.testing.assert_array_equal(pos[t:], np.repeat(pos[t][None], d.n_frames - t, axis=0))


def test_steps_have_length_one_except_landing_and_still_frames():
    pos = synthesize(1).positions["demo01"]
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    unit = np.isclose(steps, 1.0, rtol=0, atol=1e-9)
    still = steps == 0
    landing = (steps > 0) & (steps < 1.0 - 1e-9)
    assert np.all(unit | still | landing)
    # 4 landings (sqrt(85)-9, sqrt(68)-8, sqrt(53)-7, sqrt(73)-8, all < 1), 4 dwells + 4 hold frames still
    assert landing.sum() == 4 and still.sum() == 8


def test_hold_changes_length_only_at_the_end():
    a = synthesize(1, hold=1)
    b = synthesize(1, hold=7)
    assert b.demos[0].n_frames - a.demos[0].n_frames == 6
    np.testing.assert_array_equal(a.truth["demo01"], b.truth["demo01"])


# -- determinism and independence of draws ----------------------------------------------------------------------
def test_same_seed_same_output_and_demos_differ():
    kw = dict(control_noise=0.25, sensor_noise=0.25, target_noise=True, video=True, image_size=32)
    a, b = synthesize(3, seed=7, **kw), synthesize(3, seed=7, **kw)
    for da, db in zip(a.demos, b.demos):
        np.testing.assert_array_equal(da.kinematics, db.kinematics)
        np.testing.assert_array_equal(da.labels, db.labels)
        np.testing.assert_array_equal(a.videos[da.id], b.videos[db.id])
    c = synthesize(3, seed=8, **kw)
    assert not np.array_equal(a.demos[0].kinematics[:5], c.demos[0].kinematics[:5])
    # different demos get different draws
    assert not np.array_equal(a.targets["demo01"], a.targets["demo02"])
    k1, k2 = a.demos[0].kinematics, a.demos[1].kinematics
    n = min(len(k1), len(k2))
    assert not np.allclose(k1[:n], k2[:n])


def test_adding_demos_keeps_the_first_ones():
    a = synthesize(2, control_noise=0.25, sensor_noise=0.1, target_noise=True, seed=3)
    b = synthesize(5, control_noise=0.25, sensor_noise=0.1, target_noise=True, seed=3)
    for d in a.demos:
        np.testing.assert_array_equal(d.kinematics, b.demos[d.id].kinematics)


def test_noise_free_task_ignores_the_seed():
    a, b = synthesize(2, seed=0), synthesize(2, seed=123)
    np.testing.assert_array_equal(a.demos[0].kinematics, b.demos[1].kinematics)


# -- noise conditions --------------------------------------------------------------------------------------------
def test_sensor_noise_is_kinematics_only_with_variance_d2():
    clean = synthesize(20, video=True, image_size=32, seed=1)
    noisy = synthesize(20, sensor_noise=0.25, video=True, image_size=32, seed=1)
    residuals = []
    for d in noisy.demos:
        # the true path and the video are those of the noise-free task
        np.testing.assert_array_equal(noisy.positions[d.id], clean.positions[d.id])
        np.testing.assert_array_equal(noisy.videos[d.id], clean.videos[d.id])
        np.testing.assert_array_equal(noisy.truth[d.id], clean.truth[d.id])
        residuals.append(d.kinematics - noisy.positions[d.id])
    r = np.concatenate(residuals).ravel()
    # 20 demos x 45 frames x 2 = 1800 draws of N(0, 0.25): sd 0.5 (not 0.25: d2 is the variance);
    # the sample variance has sd about 0.25 * sqrt(2/1800) = 0.008, so +-0.04 is a 5-sigma band.
    assert r.size == 1800
    assert abs(r.var() - 0.25) < 0.04
    assert abs(r.mean()) < 0.06


def test_control_noise_perturbs_unit_steps_with_variance_d1():
    task = synthesize(20, control_noise=0.25, seed=2)
    residuals = []
    for d in task.demos:
        pos, seg, targets = task.positions[d.id], d.labels.astype(int), task.targets[d.id]
        np.testing.assert_array_equal(d.kinematics, pos)  # no sensor noise: recorded == true
        for t in range(len(pos) - 1):
            target = targets[min(seg[t + 1], 4)]  # segment s moves towards targets[s]; the hold sits on targets[4]
            if seg[t] != seg[t + 1] or np.array_equal(pos[t], pos[t + 1]):
                continue  # the first step of a reach leaves from the dwell; still frames have no noise
            diff = target - pos[t]
            if np.array_equal(pos[t + 1], target):
                assert np.linalg.norm(diff) <= 1.0 + 1e-12  # landing only from within one step, exactly
                continue
            residuals.append(pos[t + 1] - pos[t] - diff / np.linalg.norm(diff))
    r = np.concatenate(residuals)
    assert len(r) > 500
    # v ~ N(0, 0.25 I): per-coordinate variance 0.25 (sd 0.5); tolerance ~5 sd of the sample variance
    assert abs(r.var() - 0.25) < 0.25 * 5 * math.sqrt(2 / r.size)
    # the transition frames still sit on the targets
    for d in task.demos:
        for k, t in enumerate(task.truth[d.id], start=1):
            np.testing.assert_array_equal(task.positions[d.id][t], task.targets[d.id][k])


def test_control_noise_first_step_of_each_reach_is_noisy_too():
    # The step leaving a dwell is a unit step + noise, so it is not exactly of length 1.
    task = synthesize(1, control_noise=0.25, seed=5)
    pos = task.positions["demo01"]
    for t in task.truth["demo01"][:3]:
        assert not math.isclose(np.linalg.norm(pos[t + 1] - pos[t]), 1.0, abs_tol=1e-9)


def test_target_noise_is_uniform_per_demo():
    task = synthesize(30, target_noise=True, seed=3)
    offsets = np.stack([task.targets[i] - TARGETS for i in task.demos.ids])
    assert np.all(np.abs(offsets) <= 1.0)
    # U(-1, 1) has variance 1/3; 30 x 5 x 2 = 300 draws
    assert abs(offsets.var() - 1 / 3) < 0.1
    assert len({tuple(np.round(task.targets[i].ravel(), 9)) for i in task.demos.ids}) == 30
    # the robot starts on its (perturbed) target 1
    for d in task.demos:
        np.testing.assert_array_equal(d.kinematics[0], task.targets[d.id][0])


def test_hide_y_drops_the_y_column():
    full = synthesize(2, control_noise=0.25, sensor_noise=0.25, seed=9)
    part = synthesize(2, control_noise=0.25, sensor_noise=0.25, hide_y=True, seed=9)
    assert part.demos.columns == ("x",)
    for d in part.demos:
        assert d.kinematics.shape == (d.n_frames, 1)
        np.testing.assert_array_equal(d.kinematics[:, 0], full.demos[d.id].kinematics[:, 0])
        np.testing.assert_array_equal(part.truth[d.id], full.truth[d.id])


# -- video frames ------------------------------------------------------------------------------------------------
def test_video_frames_show_the_robot_at_the_true_position():
    task = synthesize(2, control_noise=0.25, sensor_noise=1.0, video=True, image_size=64, seed=11)
    for d in task.demos:
        frames = task.videos[d.id]
        assert frames.shape == (d.n_frames, 64, 64, 3) and frames.dtype == np.uint8
        pos = task.positions[d.id]
        for t in range(d.n_frames):
            col, row = to_pixel(pos[t], 64)
            np.testing.assert_array_equal(frames[t, round(row), round(col)], BLUE)
            # the blue disc is where the true position is, not where the noisy reading is
            blue = np.argwhere(np.all(frames[t] == BLUE, axis=-1))
            assert blue.size
            centre = blue.mean(axis=0)
            assert abs(centre[0] - row) <= 1.0 and abs(centre[1] - col) <= 1.0
        np.testing.assert_array_equal(frames[0, 0, 0], WHITE)  # background; no trail


def test_video_frame_shows_the_active_target():
    task = synthesize(1, video=True, image_size=64)
    frames, truth = task.videos["demo01"], task.truth["demo01"]
    # frame 1 (reach 1, robot near target 1): target 2 (3, 10) is drawn as a yellow disc with a red edge
    col, row = to_pixel((3.0, 10.0), 64)
    np.testing.assert_array_equal(frames[1, round(row), round(col)], YELLOW)
    red = np.all(frames[1] == [255, 0, 0], axis=-1)
    assert red.any()
    rr, cc = np.argwhere(red).mean(axis=0)
    assert abs(rr - row) < 1.0 and abs(cc - col) < 1.0
    # the first frame of reach 2 shows target 3 (5, 2), and target 2 is gone
    t = truth[0] + 1
    col3, row3 = to_pixel((5.0, 2.0), 64)
    np.testing.assert_array_equal(frames[t, round(row3), round(col3)], YELLOW)
    yellow = np.argwhere(np.all(frames[t] == YELLOW, axis=-1))
    assert np.all(np.abs(yellow - [row3, col3]).max(axis=1) <= 5)


def test_render_frame_is_rgb_with_y_up():
    img = render_frame((0.0, 12.0), (10.0, 0.0), 100)
    # (0, 12) is left and high: y up means a small row index
    blue = np.argwhere(np.all(img == BLUE, axis=-1)).mean(axis=0)
    yellow = np.argwhere(np.all(img == YELLOW, axis=-1)).mean(axis=0)
    assert blue[0] < 50 and blue[1] < 50
    assert yellow[0] > 50 and yellow[1] > 50
    np.testing.assert_allclose(blue, [(15 - 12) * 5 - 0.5, (0 + 5) * 5 - 0.5], atol=1.0)


# -- validation --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_demos=0),
        dict(control_noise=-0.1),
        dict(sensor_noise=float("nan")),
        dict(hold=0),
        dict(image_size=4),
        dict(seed=-1),
        dict(n_demos=2.5),
    ],
)
def test_bad_arguments_are_input_errors(kwargs):
    with pytest.raises(InputError):
        synthesize(**kwargs)


def test_simulate_path_rejects_bad_targets():
    with pytest.raises(ValueError):
        simulate_path(np.zeros((1, 2)))


# -- writing -----------------------------------------------------------------------------------------------------
def test_write_round_trips_through_load_demos(tmp_path):
    pytest.importorskip("tscdl_bayes.data.folder")
    load = pytest.importorskip("tscdl_bayes.data.load")
    cv2 = pytest.importorskip("cv2")
    task = synthesize(3, sensor_noise=0.25, video=True, image_size=32, seed=5)
    out = task.write(tmp_path / "synth")
    assert out == tmp_path / "synth"
    truth = (out / "truth.csv").read_text().splitlines()
    assert truth[0] == "demo,frame"
    assert truth[1:5] == ["demo01,12", "demo01,22", "demo01,31", "demo01,40"]  # 1-based
    assert len(truth) == 1 + 3 * 4
    meta = json.loads((out / "synth.json").read_text())
    assert meta["sensor_noise"] == 0.25 and meta["n_demos"] == 3

    loaded = load.load_demos(out)
    assert loaded.ids == task.demos.ids
    for d in task.demos:
        back = loaded[d.id]
        np.testing.assert_allclose(back.kinematics, d.kinematics, rtol=0, atol=1e-9)
        assert back.columns == d.columns
        np.testing.assert_array_equal(back.labels, d.labels)
        assert back.video is not None and back.video.suffix == ".avi"
        cap = cv2.VideoCapture(str(back.video))
        n = 0
        first = None
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if first is None:
                first = frame
            n += 1
        cap.release()
        assert n == d.n_frames
        # MJPG is lossy; the decoded first frame is close to the RGB original once converted back from BGR
        rgb = cv2.cvtColor(first, cv2.COLOR_BGR2RGB).astype(int)
        assert np.abs(rgb - task.videos[d.id][0].astype(int)).mean() < 10


def test_write_refuses_a_non_empty_folder(tmp_path):
    pytest.importorskip("tscdl_bayes.data.folder")
    (tmp_path / "keep.txt").write_text("mine")
    task = synthesize(1)
    with pytest.raises(InputError):
        task.write(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]
