"""``frontier4d demo``: explore one map with one policy and draw the result (the README's main job)."""

from __future__ import annotations

import argparse
import json
import time

from frontier4d.cli import path_arg
from frontier4d.config import EnvConfig, check_int


def default_policy() -> str:
    """The shipped learned policy when its weights are present, else the greedy baseline."""
    from frontier4d.agents.base import available_policies

    if "dgcnn" in available_policies():
        from frontier4d.agents import dgcnn

        if dgcnn.SHIPPED_WEIGHTS.is_file():
            return "dgcnn"
    return "greedy"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="explore one map (default: a built-in generated floor plan) and draw it")
    p.add_argument("--out", default="demo_out", type=path_arg, help="output folder (default: demo_out)")
    p.add_argument("--map", default="generated:0", help="map spec (default: generated:0)")
    p.add_argument("--policy", default=None, help="policy name (default: dgcnn if shipped, else greedy)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (start pose, laser noise)")
    p.add_argument("--checkpoint", default=None, metavar="PATH", help="weights of the learned policy")
    p.add_argument(
        "--option",
        action="append",
        default=[],
        dest="options",
        metavar="POLICY.NAME=VALUE",
        help="a keyword argument for the policy, as in `frontier4d evaluate`; repeatable",
    )
    p.add_argument(
        "--policy-module",
        action="append",
        default=[],
        metavar="MODULE|FILE.py",
        help="import a module or .py file that registers more policies first; repeatable",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from frontier4d.agents import make_policy
    from frontier4d.agents.base import import_policy_module, policy_options
    from frontier4d.env.local import make_env_from_id
    from frontier4d.eval.cli import checkpoint_kwargs, option_kwargs
    from frontier4d.eval.records import output_folder
    from frontier4d.viz.sim import draw_belief

    # every input is checked (policy, map, start, output folder) before the episode runs
    check_int("--seed", args.seed, 0)
    for m in args.policy_module:  # before the name is checked
        import_policy_module(m)
    name = args.policy if args.policy is not None else default_policy()
    policy_options(name)  # an unknown name is said as such before its options are read
    kwargs = option_kwargs([name], args.options)
    if args.checkpoint is not None:
        kwargs.setdefault(name, {}).update(checkpoint_kwargs([name], [args.checkpoint]).get(name, {}))
    policy = make_policy(name, **kwargs.get(name, {}))
    config = EnvConfig()
    # the frontier env, or the one the policy names (cnn: the local-observation env), as in evaluate
    env = make_env_from_id(getattr(policy, "env_id", "frontier4d/Explore-v0"), config, maps=[args.map])
    t0 = time.perf_counter()
    obs, info = env.reset(seed=args.seed)
    out = output_folder(args.out, "demo output folder")
    policy.reset(env, seed=args.seed)
    done = info["explored_ratio"] >= config.explored_ratio_goal or info.get("n_frontier_points") == 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    wall = time.perf_counter() - t0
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
        "explored_ratio": info["explored_ratio"],
        "path_at_95_m": info["path_at_goal_m"],
        "path_length_m": info["path_length_m"],
        "decisions": info["decisions"],
        "steps": info["steps"],
        "collisions": info["collisions"],
        "wall_s": round(wall, 3),
    }
    (out / "episode.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    print(f"wrote {png} and {out / 'episode.json'}")
    return 0
