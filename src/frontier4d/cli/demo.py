"""``frontier4d demo``: explore one map with one policy and draw the result (the README's main job)."""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

from frontier4d.cli import path_arg
from frontier4d.cli.run_args import (
    add_comm_range_argument,
    add_policy_arguments,
    checkpoint_kwargs,
    option_kwargs,
)
from frontier4d.config import EnvConfig, check_int
from frontier4d.env import path_at_goal_or_none
from frontier4d.env.local import make_env_from_id
from frontier4d.errors import ConfigError, Frontier4DWarning
from frontier4d.evaluation.records import output_folder
from frontier4d.overrides import override
from frontier4d.policies import make_policy
from frontier4d.policies.registry import available_policies, import_policy_module, policy_options
from frontier4d.team.demo import run_team_demo
from frontier4d.viz.cloud import EpisodeRecorder, plot_cloud, write_gif
from frontier4d.viz.sim import draw_belief


def default_policy() -> str:
    """The shipped learned policy when its weights are present, else the greedy baseline."""

    if "dgcnn" in available_policies():
        # lazy: torch loads only when this command runs, not for every `frontier4d` call
        from frontier4d.policies import dgcnn

        if dgcnn.SHIPPED_WEIGHTS.is_file():
            return "dgcnn"
    return "greedy"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="explore one map (default: a built-in generated floor plan) and draw it")
    p.add_argument("--out", default="demo_out", type=path_arg, help="output folder (default: demo_out)")
    p.add_argument("--map", default="generated:0", help="map spec (default: generated:0)")
    p.add_argument("--policy", default=None, help="policy name (default: dgcnn if shipped, else greedy)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (start pose, laser noise)")
    add_policy_arguments(p, checkpoint_help="weights of the learned policy")
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="an environment setting, as in `frontier4d evaluate` (e.g. sim.laser_range_m=4); repeatable",
    )
    p.add_argument(
        "--gif",
        action="store_true",
        help="also write exploration.gif: the belief and path after each decision (at most 200 "
        "frames, evenly spaced)",
    )
    p.add_argument(
        "--cloud-at",
        type=int,
        action="append",
        default=[],
        metavar="N",
        help="also draw the 4D point cloud at decision N (0: after the start scan) with the policy's "
        "scores when it has them (dgcnn: Q-values) to cloud_NNNN.png; repeatable",
    )
    p.add_argument(
        "--robots",
        default=None,
        metavar="K",
        help="explore with a team of K robots (frontier4d.team; default policy team_tour): team.png, and "
        "team.gif with --gif, the robots in colours (docs/team.md)",
    )
    add_comm_range_argument(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:

    if args.robots is not None:
        return run_team_demo(args)
    if args.comm_range_m is not None:
        raise ConfigError("--comm-range-m needs --robots (a team)")
    # every input is checked (policy, map, start, output folder) before the episode runs
    check_int("--seed", args.seed, 0)
    for n in args.cloud_at:
        check_int("--cloud-at", n, 0)
    for m in args.policy_module:  # before the name is checked
        import_policy_module(m)
    name = args.policy if args.policy is not None else default_policy()
    policy_options(name)  # an unknown name is said as such before its options are read
    kwargs = option_kwargs([name], args.options, "--policy")
    if args.checkpoint is not None:
        ckpt = checkpoint_kwargs([name], [args.checkpoint], "--policy")
        kwargs.setdefault(name, {}).update(ckpt.get(name, {}))
    policy = make_policy(name, **kwargs.get(name, {}))
    config = override(EnvConfig(), args.env)
    # the frontier env, or the one the policy names (cnn: the local-observation env), as in evaluate
    env_id = getattr(policy, "env_id", "frontier4d/Explore-v0")
    if args.cloud_at and env_id != "frontier4d/Explore-v0":
        raise ConfigError(f"--cloud-at: policy {name!r} acts on {env_id}, which has no point cloud")
    env = make_env_from_id(env_id, config, maps=[args.map])
    t0 = time.perf_counter()
    obs, info = env.reset(seed=args.seed)
    out = output_folder(args.out, "demo output folder")
    policy.reset(env, seed=args.seed)
    frames = EpisodeRecorder() if args.gif else None
    if frames is not None:
        frames.record(env.unwrapped.sim)
    clouds, draw_s = [], 0.0
    done = info["explored_ratio"] >= config.explored_ratio_goal or info.get("n_frontier_points") == 0
    while not done:
        action = policy.act(obs)
        if info["decisions"] in args.cloud_at:
            d0 = time.perf_counter()
            clouds.append(_draw_cloud(env, policy, name, obs, action, info["decisions"], out))
            draw_s += time.perf_counter() - d0
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if frames is not None:
            d0 = time.perf_counter()
            frames.record(env.unwrapped.sim)
            draw_s += time.perf_counter() - d0
    wall = time.perf_counter() - t0 - draw_s
    written = []
    if frames is not None:
        written.append(write_gif(frames.frames(), out / "exploration.gif"))
    late = sorted(n for n in set(args.cloud_at) if n >= info["decisions"])
    if late:
        warnings.warn(
            f"--cloud-at {', '.join(map(str, late))}: the episode ended after {info['decisions']} decisions",
            Frontier4DWarning,
            stacklevel=2,
        )
    png = draw_belief(
        env.sim,
        out / "exploration.png",
        ground_truth=True,
        title=f"{info['map_name']} - {name}: {info['explored_ratio']:.1%} explored, "
        f"{info['path_length_m']:.1f} m",
    )
    summary = {
        "map": info["map_name"],
        "policy": name,
        "policy_kwargs": kwargs.get(name, {}),
        "seed": args.seed,
        "env": list(args.env),
        "explored_ratio": info["explored_ratio"],
        "path_at_95_m": path_at_goal_or_none(info),
        "path_length_m": info["path_length_m"],
        "decisions": info["decisions"],
        "steps": info["steps"],
        "collisions": info["collisions"],
        "wall_s": round(wall, 3),
    }
    (out / "episode.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    print(f"wrote {', '.join(str(f) for f in [png, *written, *clouds])} and {out / 'episode.json'}")
    return 0


def _draw_cloud(env, policy, name: str, obs: dict, action: int, decision: int, out):
    """``cloud_NNNN.png``: the observation's cloud, scored by the policy's ``q_values`` when it gives one
    per row, with the rows its ``allowed_rows`` mask leaves out crossed."""

    sim = env.unwrapped.sim
    robot = sim.start_frame.world_to_start(sim.pose[:2])
    n_rows = len(np.asarray(obs["points"]))
    q = getattr(policy, "q_values", None)
    scores = np.asarray(q(obs)) if callable(q) else None
    if scores is not None and scores.shape != (n_rows,):  # not one score per row (weight: per weight)
        scores = None
    mask = getattr(policy, "allowed_rows", None)
    allowed = mask(obs) if callable(mask) else None
    return plot_cloud(
        obs,
        out / f"cloud_{decision:04d}.png",
        scores=scores,
        chosen=action,
        robot_xy=robot,
        # the rows the mask leaves out, among those scored (the voxel representatives)
        excluded=None
        if allowed is None or scores is None
        else ~np.asarray(allowed, bool) & np.isfinite(scores),
        title=f"{sim.map_name or 'map'} - decision {decision}: {obs_frontier_count(obs)} frontier points, "
        f"{'Q-values of ' + name if scores is not None else 'colour: geodesic distance'}",
    )


def obs_frontier_count(obs: dict) -> int:
    return int(np.asarray(obs["frontier_mask"]).sum())
