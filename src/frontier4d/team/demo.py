"""``frontier4d demo --robots K``: one team episode on one map, drawn (team.png, team.gif with --gif)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any

from frontier4d.config import EnvConfig, check_int
from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import output_folder
from frontier4d.overrides import override
from frontier4d.team.env import TeamExploreEnv
from frontier4d.team.evaluate import cli_team_config, robots_list, team_option_kwargs
from frontier4d.team.planners import make_team_policy
from frontier4d.viz.cloud import write_gif
from frontier4d.viz.team import TeamRecorder, save_team_png


def run_team_demo(args: argparse.Namespace) -> int:
    """The demo's map, seed, --env and --option with a team of ``--robots`` robots and ``--policy``
    (default ``team_tour``); writes ``team.png``, ``team.gif`` (with ``--gif``) and ``team_episode.json``."""
    check_int("--seed", args.seed, 0)
    sizes = robots_list(args.robots)
    if len(sizes) != 1:
        raise ConfigError(f"demo --robots takes one team size, got {args.robots!r}")
    if args.cloud_at:
        raise ConfigError("--cloud-at is not available with --robots")
    name = args.policy if args.policy is not None else "team_tour"
    ckpt = [args.checkpoint] if args.checkpoint is not None else []
    kwargs = team_option_kwargs([name], args.options, ckpt).get(name, {})
    policy = make_team_policy(name, **kwargs)
    config = override(EnvConfig(), args.env)
    team = dataclasses.replace(cli_team_config(args), robots=sizes[0])
    env = TeamExploreEnv(maps=[args.map], config=config, team=team)
    t0 = time.perf_counter()
    obs, info = env.reset(seed=args.seed)
    out = output_folder(args.out, "demo output folder")
    policy.reset(env, seed=args.seed)
    frames = TeamRecorder() if args.gif else None
    done = env.ended
    while not done:
        if frames is not None:
            frames.record(env)
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    if frames is not None:
        frames.record(env)
    wall = time.perf_counter() - t0
    written = [
        save_team_png(
            env.team,
            out / "team.png",
            f"{info['map_name']} - {name}, {sizes[0]} robots: {info['explored_ratio']:.1%} explored, "
            f"makespan {_m(info['makespan_m'])}",
        )
    ]
    if frames is not None:
        written.append(write_gif(frames.frames(), out / "team.gif"))
    summary: dict[str, Any] = {
        "map": info["map_name"],
        "policy": name,
        "policy_kwargs": kwargs,
        "robots": sizes[0],
        "seed": args.seed,
        "env": list(args.env),
        **{k: info[k] for k in ("explored_ratio", "makespan_m", "team_path_m", "decisions", "ticks")},
        **{k: info[k] for k in ("collisions", "contacts", "blocked_ticks")},
        "decision_ends": env.episode_trace().decision_ends,
        "wall_s": round(wall, 3),
        "team_config": dataclasses.asdict(env.team_config),
    }
    (out / "team_episode.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    print(f"wrote {', '.join(str(f) for f in written)} and {out / 'team_episode.json'}")
    return 0


def _m(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f} m"
