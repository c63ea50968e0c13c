"""Rendering of GRRSlam-v0: frame shape and content, human mode headless, RecordVideo."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import gymnasium as gym
import numpy as np
import pytest

import grr_env  # noqa: F401  (registers GRRSlam-v0)
from agents.policies import RandomPolicy
from grr_env import render
from grr_env.env import GRRSlamEnv


def count_color(frame: np.ndarray, color: tuple[int, int, int]) -> int:
    return int(np.count_nonzero(np.all(frame == np.asarray(color, dtype=np.uint8), axis=-1)))


def has_color(frame: np.ndarray, color: tuple[int, int, int]) -> bool:
    return count_color(frame, color) > 0


LEGEND_SWATCH = 5 * 5  # pixels of one legend entry's colour square (inside its rim)


def drive(env: GRRSlamEnv, steps: int, seed: int = 0) -> dict[str, object]:
    env.reset(seed=seed)
    info: dict[str, object] = {}
    for t in range(steps):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.3 * math.sin(t / 12)], np.float32))
        if term or trunc:
            break
    return info


def test_rgb_array_frames() -> None:
    env = GRRSlamEnv(render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert f0 is not None
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    assert f0.shape[0] == 480 and f0.shape[1] % 16 == 0
    again = env.render()
    assert again is not None and again is not f0
    np.testing.assert_array_equal(f0, again)  # one state, one frame
    drive(env, 30)
    f1 = env.render()
    assert f1 is not None and f1.shape == f0.shape
    assert np.count_nonzero(np.any(f1 != f0, axis=-1)) > 100  # another state, another frame
    assert has_color(f1, render.TRUE) and has_color(f1, render.EST)
    assert has_color(f1, render.WALL) and has_color(f1, render.EST_LM)


def test_frame_height_is_configurable() -> None:
    env = GRRSlamEnv(render_mode="rgb_array", config={"render_height": 240})
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape[0] == 240 and frame.shape[1] % 16 == 0


def test_grr_frames_show_selected_particles_and_rsr_frames_do_not() -> None:
    env = GRRSlamEnv(resampler="grr", render_mode="rgb_array")
    policy = RandomPolicy(env, seed=0)
    obs, _ = env.reset(seed=0)
    frame = None
    for _ in range(400):
        obs, _, term, _, info = env.step(policy.predict(obs)[0])
        if info["grr_selected"] > 0:
            frame = env.render()
            break
        if term:
            obs, _ = env.reset()
    assert frame is not None, "GRR never selected particles"
    assert count_color(frame, render.SELECTED) > LEGEND_SWATCH  # rings beyond the legend's
    assert has_color(frame, render.CELL)

    rsr = GRRSlamEnv(resampler="rsr", render_mode="rgb_array")
    drive(rsr, 60)
    frame = rsr.render()
    assert frame is not None
    assert count_color(frame, render.SELECTED) == LEGEND_SWATCH  # only the legend's swatch


def test_render_without_mode_warns_and_returns_none() -> None:
    env = GRRSlamEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render mode"):
        assert env.render() is None


def test_human_mode_headless_is_a_logged_no_op(caplog: pytest.LogCaptureFixture) -> None:
    env = GRRSlamEnv(render_mode="human")
    with caplog.at_level(logging.INFO, logger="grr_env.render"):
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.array([1.0, 0.0], np.float32))
        assert env.render() is None
    assert any("not interactive" in r.message for r in caplog.records)
    env.close()
    env.close()  # idempotent


def test_record_video_writes_a_file(tmp_path: Path) -> None:
    env = gym.make("GRRSlam-v0", render_mode="rgb_array", config={"max_steps": 15})
    env = gym.wrappers.RecordVideo(
        env,
        video_folder=str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.array([1.0, 0.0], np.float32))
        done = term or trunc
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


# ------------------------------------------------------------------------------ primitives
def test_ellipse_outline_lies_on_the_chi2_contour() -> None:
    cov = np.array([[[0.5, 0.2], [0.2, 0.3]], [[2.0, 0.0], [0.0, 1e-6]]])
    means = np.array([[1.0, -2.0], [0.0, 0.0]])
    pts = render.ellipse_polylines(means, cov)
    assert pts.shape == (2, 25, 2)
    d = pts[0] - means[0]
    m = np.einsum("ki,ij,kj->k", d, np.linalg.inv(cov[0]), d)
    np.testing.assert_allclose(m, render.ELLIPSE_CHI2, rtol=1e-9)
    np.testing.assert_allclose(pts[0, 0], pts[0, -1])  # closed


def test_segments_are_clipped_to_their_panel() -> None:
    img = np.zeros((50, 100, 3), dtype=np.uint8)
    view = render._View.fit(0, 0, 50, 50, 0.0, 1.0, 0.0, 1.0)
    canvas = render._Canvas(img)
    seg = np.array([[-5.0, 0.5, 10.0, 0.5], [3.0, 3.0, 4.0, 4.0]])  # crossing, and outside
    canvas.segments(view, seg, (255, 0, 0))
    lit = np.argwhere(np.any(img != 0, axis=-1))
    assert lit.size and lit[:, 1].max() < 50  # nothing drawn right of the panel
    assert set(lit[:, 0].tolist()) == {round(49 - 0.5 * 50)}  # one horizontal row


def test_renderer_rejects_tiny_frames() -> None:
    with pytest.raises(ValueError, match="96"):
        render.Renderer((0.0, 1.0, 0.0, 1.0), np.zeros((0, 4)), height=50)


def test_every_mark_has_a_legend_entry() -> None:
    palette = {
        name: value
        for name, value in vars(render).items()
        if name.isupper()
        and isinstance(value, tuple)
        and len(value) == 3
        and all(isinstance(c, int) for c in value)
    }
    legend = dict((color, label) for label, color in render.LEGEND)
    assert len(legend) == len(render.LEGEND), "two legend entries share a colour"
    unlabelled = [n for n, c in palette.items() if c not in legend and n not in ("WHITE", "TEXT")]
    assert not unlabelled, f"colours drawn without a legend entry: {unlabelled}"
    assert "collision" in legend[render.COLLIDED]

    env = GRRSlamEnv(render_mode="rgb_array")
    env.reset(seed=0)
    calm = env.render()
    assert calm is not None
    assert count_color(calm, render.COLLIDED) == LEGEND_SWATCH  # only the swatch
    for color in legend:
        assert count_color(calm, color) >= LEGEND_SWATCH, legend[color]
    # drive into the wall the start faces: the zoom turns pink
    env.reset(seed=0, options={"start_pose": [12.5, 10.75, math.pi / 2]})
    for _ in range(200):
        _, _, term, _, _ = env.step(np.array([1.0, 0.0], np.float32))
        if term:
            break
    assert term
    hit = env.render()
    assert hit is not None
    assert count_color(hit, render.COLLIDED) > 100 * LEGEND_SWATCH
    # the estimate-to-truth line is drawn beyond its legend swatch
    assert count_color(hit, render.ERROR) > LEGEND_SWATCH


@pytest.mark.parametrize("height", [96, 120, 150])
def test_small_frames_render_whole(height: int) -> None:
    """Every allowed frame height renders (text placed off a small canvas is cropped)."""
    env = gym.make("GRRSlam-v0", render_mode="rgb_array", config={"render_height": height})
    env.reset(seed=0)
    env.step(np.array([0.5, 0.0], dtype=np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.shape[0] == height and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


def test_text_off_the_canvas_is_cropped_not_misplaced() -> None:
    img = np.full((40, 60, 3), 255, dtype=np.uint8)
    canvas = render._Canvas(img)
    full = canvas.text(10, 10, "ab")
    assert full > 4
    img[:] = 255
    assert canvas.text(-3, -4, "ab") == full  # the advance is the text's height, cropped or not
    changed = np.argwhere(np.any(img != 255, axis=2))
    assert changed.size and changed[:, 0].max() < full - 4 and changed[:, 1].max() < 60
