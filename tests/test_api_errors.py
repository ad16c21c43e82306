"""Bad inputs to the Python API raise one frontier4d error naming the problem (no deep exceptions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.config import EnvConfig, NavConfig, RewardConfig, SimConfig, StateConfig
from frontier4d.errors import ActionError, ConfigError, MapError, PoseError
from frontier4d.maps import OccupancyMap
from frontier4d.sim import Simulator

RES = 1.0 / 16


def room(h: int = 24, w: int = 32) -> OccupancyMap:
    """A walled room with a 2x2-cell pillar at rows 10-11, cols 14-15."""
    g = np.zeros((h, w), np.uint8)
    g[[0, -1], :] = 1
    g[:, [0, -1]] = 1
    g[10:12, 14:16] = 1
    return OccupancyMap(g, RES, name="room", source="room.npy")


@pytest.mark.parametrize(
    ("grid", "res", "match"),
    [
        (np.ones((8, 8), np.uint8), RES, "no free space"),
        (np.zeros((0, 5), np.uint8), RES, "non-empty 2-D"),
        (np.zeros(5, np.uint8), RES, "non-empty 2-D"),
        (np.zeros((5, 5), np.uint8), 0.0, "resolution"),
        (np.zeros((5, 5), np.uint8), -RES, "resolution"),
    ],
    ids=["all-obstacle", "empty", "1-d", "zero-res", "negative-res"],
)
def test_bad_occupancy_map(grid, res, match) -> None:
    with pytest.raises(MapError, match=match):
        OccupancyMap(grid, res, source="bad.npy")


def test_robot_fits_nowhere_names_the_map() -> None:
    g = np.ones((20, 20), np.uint8)
    g[10, 2:18] = 0  # free, but one cell wide: the 0.15 m disc needs ~5 cells
    m = OccupancyMap(g, RES, name="slit", source="maps/slit.npy")
    with pytest.raises(MapError, match=r"maps/slit\.npy: no cell where the robot's disc"):
        Simulator(m, SimConfig(), np.random.default_rng(0))


@pytest.mark.parametrize(
    ("pose", "match"),
    [
        ((14.5 * RES, 10.5 * RES, 0.0), "inside an obstacle"),  # on the pillar
        ((0.5 * RES, 5.5 * RES, 0.0), "inside an obstacle"),  # on the outer wall
        ((17.5 * RES, 10.5 * RES, 0.0), "disc"),  # free cell next to the pillar
        ((-0.1, 0.5, 0.0), "outside the map"),
        ((0.5, 24 * RES + 0.01, 0.0), "outside the map"),
        ((math.nan, 0.5, 0.0), "finite"),
        ((0.5, 0.5), "three numbers"),
        ("here", "three numbers"),
        (("1", "1", "0"), "three numbers"),  # float("1") would read it
        ((True, 0.5, 0.0), "three numbers"),
    ],
    ids=["pillar", "wall", "disc-overlap", "x<0", "y>h", "nan", "two-numbers", "string", "strings", "bool"],
)
def test_bad_start_pose(pose, match) -> None:
    sim = Simulator(room(), SimConfig(), np.random.default_rng(0))
    with pytest.raises(PoseError, match=match):
        sim.reset(start_pose=pose)
    sim.reset(start_pose=(6.5 * RES, 6.5 * RES, 0.0))  # a good pose still works afterwards


@pytest.mark.parametrize(
    ("pose", "match"), [((14.5 * RES, 10.5 * RES, 0.0), "inside an obstacle"), ((9.0, 0.5, 0.0), "outside")]
)
def test_env_reset_bad_start_pose(pose, match) -> None:
    from frontier4d.env import ExploreEnv

    env = ExploreEnv(maps=[room()])
    with pytest.raises(PoseError, match=match):
        env.reset(seed=0, options={"start_pose": pose})


def test_env_reset_bad_map_option(tmp_path) -> None:
    from frontier4d.env import ExploreEnv

    env = ExploreEnv(maps=[room()])
    with pytest.raises(MapError, match="missing.json"):
        env.reset(seed=0, options={"map": str(tmp_path / "missing.json")})


@pytest.mark.parametrize(
    ("grid", "res", "match"),
    [
        (np.zeros((5, 5), np.uint8), "0.1", "resolution must be a positive number"),
        (np.zeros((5, 5), np.uint8), None, "resolution must be a positive number"),
        (np.zeros((5, 5), np.uint8), math.inf, "resolution must be a positive number"),
        ([[0, 1], [0]], RES, "rows of equal length"),
    ],
    ids=["str-res", "none-res", "inf-res", "ragged"],
)
def test_bad_occupancy_map_types(grid, res, match) -> None:
    with pytest.raises(MapError, match=match):
        OccupancyMap(grid, res, source="bad.npy")


@pytest.mark.parametrize("env_name", ["explore", "local"])
def test_env_map_list_and_reset_options(env_name) -> None:
    from frontier4d.env import ExploreEnv
    from frontier4d.env.local import LocalExploreEnv

    make = ExploreEnv if env_name == "explore" else LocalExploreEnv
    assert make(maps=room()).reset(seed=0)[1]["map_name"] == "room"  # one map, not a list of one
    for bad in ([5], [None], [["room.npy"]]):
        with pytest.raises(ConfigError, match="a map must be a map spec"):
            make(maps=bad)
    env = make(maps=[room()])
    for options, match in [
        ("start", "reset options must be a dict"),
        ({"start-pose": (0.5, 0.5, 0.0)}, "unknown reset option.*'start-pose'.*available: map, start_pose"),
        ({"map": 5}, "reset option 'map': a map must be a map spec"),
        ({"map": ["room.npy"]}, "reset option 'map'"),
    ]:
        with pytest.raises(ConfigError, match=match):
            env.reset(seed=0, options=options)


@pytest.mark.parametrize("env_name", ["explore", "local"])
def test_env_failed_reset_leaves_no_episode(env_name) -> None:
    from frontier4d.env import ExploreEnv
    from frontier4d.env.local import LocalExploreEnv

    env = (ExploreEnv if env_name == "explore" else LocalExploreEnv)(maps=[room()])
    env.reset(seed=0)
    with pytest.raises(PoseError, match="inside an obstacle"):
        env.reset(seed=0, options={"start_pose": (14.5 * RES, 10.5 * RES, 0.0)})
    with pytest.raises(ActionError, match=r"call reset\(\) before step\(\)"):
        env.step(0)  # neither the old episode nor a simulator that was never reset


@pytest.mark.parametrize("env_name", ["explore", "local"])
@pytest.mark.parametrize("action", [1.5, True, np.bool_(False), "1", np.float64(np.nan)])
def test_env_non_integer_actions(env_name, action) -> None:
    from frontier4d.env import ExploreEnv
    from frontier4d.env.local import LocalExploreEnv

    env = (ExploreEnv if env_name == "explore" else LocalExploreEnv)(maps=[room()])
    env.reset(seed=0)
    with pytest.raises(ActionError, match="action must be"):
        env.step(action)
    env.step(np.int64(1))  # numpy integers are fine


def test_sample_start_pose_bad_config() -> None:
    from frontier4d.env import sample_start_pose

    with pytest.raises(ConfigError, match="sim_config must be a SimConfig, got NoneType"):
        sample_start_pose(room(), None, np.random.default_rng(0))


def test_env_state_overflow_leaves_no_episode() -> None:
    from frontier4d.config import EnvConfig
    from frontier4d.env import ExploreEnv

    env = ExploreEnv(maps=[room()], config=EnvConfig(max_points=8))
    with pytest.raises(ConfigError, match="more than EnvConfig.max_points=8"):
        env.reset(seed=0)
    with pytest.raises(ActionError, match=r"call reset\(\) before step\(\)"):
        env.step(0)  # not a decision on the state that did not fit


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"max_points": 0}, "EnvConfig.max_points must be an integer >= 1, got 0"),
        ({"max_points": -5}, "EnvConfig.max_points must be an integer >= 1"),
        ({"max_decisions": "a"}, "EnvConfig.max_decisions must be an int, got 'a'"),
        ({"max_decisions": 0}, "EnvConfig.max_decisions"),
        ({"explored_ratio_goal": 2.0}, r"explored_ratio_goal must be in \(0, 1\], got 2.0"),
        ({"explored_ratio_goal": -1.0}, "explored_ratio_goal"),
        ({"explored_ratio_goal": math.nan}, "explored_ratio_goal"),
        ({"sim": {"meter2pixel": 16}}, "EnvConfig.sim must be a SimConfig, got dict"),
        ({"sim": SimConfig(laser_range_m=0)}, "laser_range_m must be finite and > 0"),
        ({"state": StateConfig(voxel_size_m=0.0)}, "StateConfig.voxel_size_m must be > 0 or None"),
        ({"nav": NavConfig(goal_tolerance_m=-1)}, "NavConfig.goal_tolerance_m must be a number >= 0"),
        ({"nav": NavConfig(replan_distance_m=math.inf)}, "NavConfig.replan_distance_m must be a number > 0"),
        ({"nav": NavConfig(map_change_stop_m2=0)}, "NavConfig.map_change_stop_m2 must be > 0"),
        ({"nav": NavConfig(max_steps_per_decision=2.5)}, "NavConfig.max_steps_per_decision"),
        ({"reward": RewardConfig(frontier_weight=math.nan)}, "RewardConfig.frontier_weight must be a finite"),
        ({"reward": RewardConfig(action_penalty="x")}, "RewardConfig.action_penalty"),
    ],
)
def test_env_config_fields_checked_at_construction(fields, match) -> None:
    from frontier4d.env import ExploreEnv

    with pytest.raises(ConfigError, match=match):
        ExploreEnv(maps=["generated:1:small"], config=EnvConfig(**fields))


def test_env_config_of_the_wrong_type() -> None:
    from frontier4d.env import ExploreEnv
    from frontier4d.env.local import LocalExploreEnv

    with pytest.raises(ConfigError, match="config must be an EnvConfig, got dict"):
        ExploreEnv(config={"max_points": 100})
    with pytest.raises(ConfigError, match="config must be a LocalEnvConfig, got EnvConfig"):
        LocalExploreEnv(config=EnvConfig())
    # the limits a user may want: no stop rule, an exact goal, the whole map
    cfg = EnvConfig(nav=NavConfig(map_change_stop_m2=math.inf, goal_tolerance_m=0.0), explored_ratio_goal=1)
    assert cfg.validate() is cfg


@pytest.mark.parametrize(
    ("option", "match"),
    [
        ({"k": True}, "TourConfig.k must be an int, got True"),
        ({"k": 1.5}, "TourConfig.k must be an int, got 1.5"),
        ({"discount": "x"}, "TourConfig.discount must be a float, got 'x'"),
        ({"commit_m": None}, None),  # None leaves the default
        ({"discount": 1}, None),  # an int is a float
    ],
)
def test_policy_option_types(option, match) -> None:
    from frontier4d.policies import make_policy

    if match is None:
        make_policy("tour", **option)
    else:
        with pytest.raises(ConfigError, match=match):
            make_policy("tour", **option)
    with pytest.raises(ConfigError, match="SimConfig.start_rotation_scan must be a bool, got 1"):
        SimConfig(start_rotation_scan=1).validate()


def test_numpy_counts_and_generated_maps_without_data(monkeypatch, tmp_path) -> None:
    # numpy integers count as integers in configs, as they did before the field checks
    cfg = EnvConfig(max_decisions=np.int64(100), nav=NavConfig(max_steps_per_decision=np.int64(400)))
    assert cfg.validate() is cfg
    import json

    from frontier4d.config import to_dict

    assert json.loads(json.dumps(to_dict(cfg)))["nav"]["max_steps_per_decision"] == 400  # run.json
    # a stale FRONTIER4D_DATA does not matter to a run on generated maps (no test split to look up)
    from frontier4d.cli.train import check_not_test_split

    monkeypatch.setenv("FRONTIER4D_DATA", str(tmp_path / "gone"))
    check_not_test_split(["generated:1:small", "generated:2"])
    with pytest.raises(MapError, match="FRONTIER4D_DATA"):
        check_not_test_split(["maps/0004d52d1aeeb8ae6de39d6bd993e992.png"])
