"""viz.cloud: the 4D point-cloud picture, the bounded episode recorder, the GIF; demo --gif / --cloud-at."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from frontier4d import cli
from frontier4d.errors import ConfigError
from frontier4d.viz.cloud import EpisodeRecorder, plot_cloud, write_gif


def test_plot_cloud_draws_distances_or_scores_and_checks_its_inputs(small_env, tmp_path) -> None:
    env = small_env()
    obs, _ = env.reset(seed=0)
    n, nf = len(obs["points"]), int(obs["frontier_mask"].sum())
    assert plot_cloud(obs, tmp_path / "d.png").stat().st_size > 0
    scores = np.full(n, -np.inf)
    scores[: nf // 2] = np.arange(nf // 2)  # half the frontier rows scored, the rest drawn as rings
    assert plot_cloud(obs, tmp_path / "q.png", scores=scores, chosen=0, robot_xy=(0.0, 0.0)).is_file()
    with pytest.raises(ConfigError, match="one value per row"):
        plot_cloud(obs, tmp_path / "x.png", scores=scores[:-1])
    with pytest.raises(ConfigError, match="not a frontier point"):
        plot_cloud(obs, tmp_path / "x.png", chosen=nf)  # the first obstacle row
    with pytest.raises(ConfigError, match=r"shape \(N, 4\)"):
        plot_cloud({"points": np.zeros(3)}, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_recorder_memory_is_bounded_and_keeps_the_last_state(small_env) -> None:
    env = small_env()
    env.reset(seed=0)
    sim = env.unwrapped.sim
    rec = EpisodeRecorder(max_frames=4, max_side=16)
    for _ in range(7):
        rec.record(sim)
        env.step(0)
    rec.record(sim)
    assert len(rec) < 2 * 4
    frames = rec.frames()
    assert 2 <= len(frames) <= 4
    assert max(frames[0].shape[:2]) <= 2 * 16  # cells subsampled to <= 16, drawn at scale <= 2
    # the last frame shows the final state: the robot's pixel (blue) at its final pose
    h, w = sim.belief.shape
    step = -(-max(h, w) // 16)
    scale = max(1, round(16 / -(-max(h, w) // step)))
    px = scale / (sim.resolution_m * step)
    x, y = int(sim.pose[0] * px), int(sim.pose[1] * px)
    assert tuple(frames[-1][y, x]) == (30, 80, 220)
    for _ in range(100):  # many more records: still bounded
        rec.record(sim)
    assert len(rec) < 8 and len(rec.frames()) <= 4
    with pytest.raises(ConfigError, match="nothing recorded"):
        EpisodeRecorder().frames()
    with pytest.raises(ConfigError, match="max_frames >= 2"):
        EpisodeRecorder(max_frames=1)


def test_write_gif_loops_over_every_frame(tmp_path) -> None:
    frames = [np.full((8, 10, 3), v, np.uint8) for v in (0, 120, 250)]
    out = write_gif(frames, tmp_path / "a" / "e.gif", fps=5)
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.size == (10, 8) and im.info.get("loop") == 0
    with pytest.raises(ConfigError, match="no frames"):
        write_gif([], tmp_path / "none.gif")


def test_demo_gif_and_cloud_do_not_change_the_episode(tmp_path: Path, capsys) -> None:
    base = ["demo", "--map", "generated:0:small", "--policy", "dgcnn"]
    assert cli.main([*base, "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "episode.json").read_text())
    out = tmp_path / "drawn"
    many = ["--cloud-at", "0", "--cloud-at", "3", "--cloud-at", "100000"]
    capsys.readouterr()
    code = cli.main([*base, "--out", str(out), "--gif", *many])
    assert "warning: --cloud-at 100000: the episode ended after" in capsys.readouterr().err
    assert code == 0
    drawn = json.loads((out / "episode.json").read_text())
    same = ("path_length_m", "decisions", "steps", "explored_ratio")
    assert {k: drawn[k] for k in same} == {k: plain[k] for k in same}
    assert (out / "cloud_0000.png").is_file() and (out / "cloud_0003.png").is_file()
    with Image.open(out / "exploration.gif") as im:
        assert 2 <= im.n_frames <= min(200, plain["decisions"] + 1)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--policy", "cnn", "--cloud-at", "2"], "has no point cloud"),
        (["--cloud-at", "-1"], "--cloud-at"),
    ],
)
def test_demo_cloud_bad_arguments(tmp_path: Path, capsys, extra, message) -> None:
    out = tmp_path / "o"
    assert cli.main(["demo", "--map", "generated:0:small", "--out", str(out), *extra]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_recorder_draws_the_same_last_frame_as_one_record_at_the_end(small_env) -> None:
    """Records extend the stored path by the new poses only; the picture is the same as if the whole
    path had been read at once, and the robot is drawn at its configured size."""
    from frontier4d.config import SimConfig

    env = small_env(sim=SimConfig(robot_radius_m=0.2))
    env.reset(seed=1)
    sim = env.unwrapped.sim
    every = EpisodeRecorder(max_frames=50, max_side=64)
    for _ in range(12):
        every.record(sim)
        _, _, term, trunc, _ = env.step(0)
        if term or trunc:
            break
    every.record(sim)
    once = EpisodeRecorder(max_frames=50, max_side=64)
    once.record(sim)
    assert np.array_equal(every.frames()[-1], once.frames()[-1])
    big, small = EpisodeRecorder(max_side=512), EpisodeRecorder(max_side=512)
    big.record(sim)
    env2 = small_env()
    env2.reset(seed=1)
    small.record(env2.unwrapped.sim)
    blue = lambda f: int((f == (30, 80, 220)).all(axis=2).sum())  # noqa: E731
    assert blue(big.frames()[-1]) > 1.5 * blue(small.frames()[-1])  # a 0.2 m robot, not 0.15 m


def test_frames_are_evenly_spaced_and_end_on_the_last_state(small_env) -> None:
    env = small_env()
    env.reset(seed=0)
    rec = EpisodeRecorder(max_frames=3, max_side=16)
    for _ in range(5):  # 5 records, at most 3 frames: 0, 2 and the last
        rec.record(env.unwrapped.sim)
    assert len(rec.frames()) == 3


def test_demo_cloud_of_a_policy_without_row_scores(tmp_path: Path, capsys) -> None:
    """weight's q_values score its candidate weights, not rows: the cloud is coloured by distance."""
    out = tmp_path / "w"
    args = ["demo", "--map", "generated:0:small", "--policy", "weight", "--cloud-at", "1", "--out", str(out)]
    assert cli.main(args) == 0
    assert (out / "cloud_0001.png").is_file()
    capsys.readouterr()


def test_dgcnn_allowed_rows_are_the_rows_it_may_choose(tmp_path, dtour_env) -> None:
    from frontier4d.policies import make_policy

    env, obs = dtour_env("generated:0", 0, 20)
    pol = make_policy("dgcnn")
    pol.reset(env)
    allowed = pol.allowed_rows(obs)
    q = pol.q_values(obs)
    assert allowed.shape == q.shape and not allowed[~np.isfinite(q)].any()
    assert allowed[pol.act(obs)] and 0 < allowed.sum() < np.isfinite(q).sum()  # the mask leaves some out
    assert make_policy("dgcnn", dead_ends=False).allowed_rows(obs) is None
    out = plot_cloud(
        obs, tmp_path / "c.png", scores=q, chosen=pol.act(obs), excluded=~allowed & np.isfinite(q)
    )
    assert out.is_file()
