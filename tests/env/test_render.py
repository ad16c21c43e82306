"""rgb_array rendering of both environments: Gymnasium's render checks, the picture, no render by default."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import frontier4d  # noqa: F401  (registers the ids)
from frontier4d.viz.sim import BELIEF_COLOURS


@pytest.mark.parametrize("env_id", ["frontier4d/Explore-v0", "frontier4d/LocalExplore-v0"])
def test_rgb_array_render(env_id) -> None:
    env = gym.make(env_id, render_mode="rgb_array", maps=["generated:0:small"])
    check_env(env.unwrapped)  # with its render checks
    env.reset(seed=0)
    first = env.render()
    sim = env.unwrapped.sim
    assert first.dtype == np.uint8 and first.shape == (*sim.belief.shape, 3)
    for _ in range(3):
        env.step(0)  # a frontier choice, or a forward command
    img = env.render()
    r, c = sim.robot_cell
    assert tuple(img[r, c]) == (30, 80, 220)  # the robot's disc, drawn on the belief
    assert (img == (220, 30, 30)).all(axis=2).any()  # and the path it drove
    known = np.isin(sim.belief, list(BELIEF_COLOURS))
    assert known.all()
    # away from the robot and its path, the picture is the belief's colours
    far = np.ones(sim.belief.shape, bool)
    far[max(r - 6, 0) : r + 7, max(c - 6, 0) : c + 7] = False
    colours = np.array([BELIEF_COLOURS[v] for v in sim.belief[far]])
    assert (img[far] == colours).all(axis=1).mean() > 0.9
    plain = gym.make(env_id, maps=["generated:0:small"])
    plain.reset(seed=0)
    assert plain.render() is None  # no render_mode: nothing drawn
