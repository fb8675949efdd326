"""OpenCV helpers: frames survive a write/read round trip (.avi MJPG, .mp4 mp4v), counts are decoded, errors are
one-line InputErrors naming the file."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.data.video import count_frames, load_video, read_frames, write_video
from tscdl_bayes.errors import InputError


def _frames(n: int = 10, size: int = 16) -> np.ndarray:
    """Smooth frames (lossy codecs keep them close): frame j has grey level 20 j plus a gentle gradient."""
    ramp = np.linspace(0, 30, size)[None, :, None]
    out = np.empty((n, size, size, 3), np.uint8)
    for j in range(n):
        out[j] = np.clip(20 * j + ramp + np.zeros((size, 1, 3)), 0, 255).astype(np.uint8)
    return out


@pytest.mark.parametrize("ext", ["avi", "mp4"])
def test_round_trip(tmp_path, ext):
    frames = _frames()
    path = write_video(tmp_path / f"v.{ext}", frames, fps=10)
    assert path.is_file()
    assert count_frames(path) == 10
    back = load_video(path)
    assert back.shape == frames.shape and back.dtype == np.uint8
    assert np.abs(back.astype(int) - frames.astype(int)).mean() < 4


@pytest.mark.parametrize("ext", ["avi", "mp4"])
def test_colour_order_is_rgb(tmp_path, ext):
    red = np.zeros((4, 16, 16, 3), np.uint8)
    red[..., 0] = 220
    back = load_video(write_video(tmp_path / f"red.{ext}", red, fps=5))
    r, g, b = back[..., 0].mean(), back[..., 1].mean(), back[..., 2].mean()
    assert r > 180 and g < 50 and b < 50


def test_read_selected_frames_in_any_order(tmp_path):
    path = write_video(tmp_path / "v.avi", _frames(), fps=10)
    levels = lambda idx: [int(round(f[:, 0].mean())) for f in read_frames(path, idx)]  # noqa: E731
    assert levels([1, 3, 3, 8]) == pytest.approx([20, 60, 60, 160], abs=3)
    assert levels([8, 0, 3]) == pytest.approx([160, 0, 60], abs=3)
    assert list(read_frames(path, [])) == []
    assert len(list(read_frames(path))) == 10


def test_frame_past_the_end_names_the_file(tmp_path):
    path = write_video(tmp_path / "v.avi", _frames(5), fps=10)
    with pytest.raises(InputError, match=r"v\.avi: has only 5 decodable frames, frame 7"):
        list(read_frames(path, [0, 6]))


def test_write_accepts_a_generator_and_leaves_nothing_on_error(tmp_path):
    path = write_video(tmp_path / "g.avi", (f for f in _frames(6)), fps=10)
    assert count_frames(path) == 6
    bad = [np.zeros((16, 16, 3), np.uint8), np.zeros((16, 16, 3), np.float32)]
    with pytest.raises(InputError, match="frame 2 has shape"):
        write_video(tmp_path / "bad.avi", bad, fps=10)
    with pytest.raises(InputError, match="no frames to write"):
        write_video(tmp_path / "empty.avi", [], fps=10)
    with pytest.raises(InputError, match="unsupported video suffix"):
        write_video(tmp_path / "v.mkv", _frames(2), fps=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.avi"]


def test_count_follows_a_rewritten_file(tmp_path):
    path = tmp_path / "v.avi"
    write_video(path, _frames(4), fps=10)
    assert count_frames(path) == 4
    write_video(path, _frames(7), fps=10)
    assert count_frames(path) == 7


def test_unreadable_and_missing_videos(tmp_path):
    (tmp_path / "junk.avi").write_bytes(b"not a video at all" * 10)
    with pytest.raises(InputError, match=r"junk\.avi: cannot be opened as a video") as err:
        count_frames(tmp_path / "junk.avi")
    assert "\n" not in str(err.value)
    with pytest.raises(InputError, match=r"nothere\.mp4: video file not found"):
        count_frames(tmp_path / "nothere.mp4")
    with pytest.raises(InputError, match="cannot be opened"):
        list(read_frames(tmp_path / "junk.avi"))
