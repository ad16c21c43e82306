"""Teach the team policy ``team_dgcnn`` the best team planner's choices with DAgger (issue 29, item 4).

As :mod:`frontier4d.learning.imitate` for one robot, over team episodes:

* **Data.** Iteration ``i`` rolls ``episodes_per_iter`` team episodes
  (:class:`~frontier4d.team.env.TeamExploreEnv`) on the training maps, each with a team size drawn from
  ``robots``. At every decision the deciding robot's state is stored as ``team_dgcnn`` sees it (its
  compact cloud with the teammates' positions and goals as points of types 2 and 3,
  :func:`~frontier4d.team.learned.team_cloud`), labelled with the teacher's choice for that robot (the
  compact frontier row of the teacher's cell, or the nearest one). The teacher (``team_tour`` by default,
  any planner of :data:`~frontier4d.team.planners.TEAM_POLICIES` whose choices are frontier rows) acts
  with probability ``beta_i = beta0 * beta_decay^i`` at every decision, else the net does. A teacher's
  :data:`~frontier4d.team.env.WAIT` (``yield_tour``) labels nothing: the state is not stored, and the
  robot waits when the teacher acts (the net never waits).
* **Loss**: the single DAgger's (:func:`~frontier4d.learning.dagger.train_epochs`: the cross-entropy of
  the softmax over the dead-end-masked frontier scores against the label), ``epochs`` passes over the
  aggregated dataset per iteration with Adam, from ``init_weights`` (default: the shipped single-robot
  weights, which a team of one acts with exactly).
* **Run folder** (``--out RUN``): ``config.json``; per finished iteration a folder
  ``iterations/NNN/`` with the weights (``dgcnn.safetensors`` + sidecar), ``optimizer.pt``, the
  iteration's new labelled states (``samples.npz``) and its metrics (``record.json``), written under a
  temporary name and renamed into place (the rename commits the iteration); then ``dgcnn.safetensors``
  (the latest weights: ``frontier4d evaluate --robots K --policies team_dgcnn --checkpoint RUN``) and
  ``metrics.jsonl`` (one line per iteration: samples, agreement of the net with the teacher on the new
  states before it trains on them, loss, makespans, times) are brought up to date from the iteration
  folders. ``resume`` continues after the last committed iteration (a half-written one is dropped) and
  gives the weights an uninterrupted run gives; ``iterations=N`` with ``resume`` extends a finished run.

Every random choice comes from ``seed``: episode ``e`` of iteration ``i`` draws its team size, resets and
tosses its mixture coins from :func:`~frontier4d.learning.dagger.episode_seed` ``(seed, i, e)``; the
shuffling and torch's generator of iteration ``i`` have the single DAgger's streams.

``python -m frontier4d.learning.team_imitate --out RUN`` (``--help``) trains on the HouseExpo train split
(:func:`frontier4d.cli.train.default_train_maps`) by default.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d import interrupt
from frontier4d.cli.train import default_train_maps
from frontier4d.config import EnvConfig, check_fields
from frontier4d.errors import CheckpointError, ConfigError, Frontier4DError
from frontier4d.learning.dagger import (
    DAGGER_SHUFFLE,
    DAGGER_TORCH,
    Dataset,
    Episode,
    episode_seed,
    iteration_line,
    run_record,
    student_choice,
    teacher_label,
    train_epochs,
)
from frontier4d.nets import FrontierQNet, obs_action
from frontier4d.nets.weights import load_policy_weights, save_policy_weights
from frontier4d.policies.dgcnn import decision_inputs, resolve_checkpoint
from frontier4d.runs import CONFIG_JSON, RunFolder, atomic_write_text, file_problem
from frontier4d.team.env import WAIT, TeamExploreEnv
from frontier4d.team.learned import team_cloud
from frontier4d.team.planners import TEAM_POLICIES, make_team_policy
from frontier4d.team.sim import MAX_ROBOTS

TEACHERS = ("team_tour", "yield_tour", "coord_greedy")
"""The team planners a run may learn from (:data:`~frontier4d.team.planners.TEAM_POLICIES`)."""

ITERATIONS_DIR = "iterations"
FINAL_WEIGHTS = "dgcnn.safetensors"
METRICS = "metrics.jsonl"
_ITERATION_FILES = ("dgcnn.safetensors", "dgcnn.json", "optimizer.pt", "samples.npz", "record.json")


@dataclass
class TeamImitateConfig:
    """The settings of a team DAgger run (recorded in ``config.json``)."""

    iterations: int = 3
    """DAgger iterations (rollouts + training each)."""
    episodes_per_iter: int = 8
    """Team episodes rolled per iteration."""
    robots: list[int] = field(default_factory=lambda: [2, 3, 4])
    """The team sizes an episode draws from (uniformly)."""
    teacher: str = "team_tour"
    """The team planner whose choices label the states (:data:`TEACHERS`)."""
    teacher_options: dict = field(default_factory=dict)
    """Keyword options of the teacher (as ``--option team_tour.NAME=VALUE`` of the evaluation)."""
    beta0: float = 1.0
    """Probability that the teacher acts, iteration 0."""
    beta_decay: float = 0.5
    """beta_i = beta0 * beta_decay ** i."""
    epochs: int = 2
    """Passes over the aggregated dataset per iteration."""
    batch_size: int = 32
    lr: float = 1e-4
    max_decisions: int = 300
    """Decisions per robot at most in a collected episode (``EnvConfig.max_decisions``; the team env
    stops after that many times K)."""
    max_points: int = 32768
    """``EnvConfig.max_points`` of the collection episodes."""

    def validate(self) -> TeamImitateConfig:
        for name in (
            "iterations",
            "episodes_per_iter",
            "epochs",
            "batch_size",
            "max_decisions",
            "max_points",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"TeamImitateConfig.{name} must be an integer >= 1, got {v!r}")
        for name in ("beta0", "beta_decay"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
                raise ConfigError(f"TeamImitateConfig.{name} must be in [0, 1], got {v!r}")
        if isinstance(self.lr, bool) or not isinstance(self.lr, (int, float)) or not self.lr > 0:
            raise ConfigError(f"TeamImitateConfig.lr must be > 0, got {self.lr!r}")
        r = self.robots
        if not isinstance(r, list) or not r or not all(_is_team_size(k) for k in r):
            raise ConfigError(
                "TeamImitateConfig.robots must be a non-empty list of team sizes 1 to "
                f"{MAX_ROBOTS}, got {r!r}"
            )
        if self.teacher not in TEACHERS:
            raise ConfigError(
                f"TeamImitateConfig.teacher must be one of {', '.join(TEACHERS)}, got {self.teacher!r}"
            )
        if not isinstance(self.teacher_options, dict):
            raise ConfigError(
                f"TeamImitateConfig.teacher_options must be an object, got {self.teacher_options!r}"
            )
        make_team_policy(self.teacher, **self.teacher_options)  # a bad option is named now
        return self

    def env_config(self) -> EnvConfig:
        """The ``EnvConfig`` of the collection episodes."""
        return replace(EnvConfig(), max_points=self.max_points, max_decisions=self.max_decisions).validate()

    @classmethod
    def from_dict(cls, data: Any) -> TeamImitateConfig:
        if not isinstance(data, dict):
            raise ConfigError(f"a team imitation config must be a JSON object, got {data!r}")
        check_fields(cls, data)
        return cls(**data).validate()


def _is_team_size(k: Any) -> bool:
    return isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= MAX_ROBOTS


def roll_team_episode(
    maps: list, env_config: EnvConfig, net: FrontierQNet, config: TeamImitateConfig, beta: float, seed: int
) -> Episode:
    """One DAgger team episode (module docstring): ``path_at_goal_m`` is its makespan (None when the team
    did not reach the goal), ``path_m`` the longest robot path."""
    rng = np.random.default_rng(seed)
    robots = int(config.robots[int(rng.integers(len(config.robots)))])
    env = TeamExploreEnv(maps=maps, config=env_config, robots=robots)
    obs, info = env.reset(seed=seed)
    teacher = TEAM_POLICIES[config.teacher](**config.teacher_options)
    teacher.reset(env)
    ep = Episode([], [], [], [], [], [], None, 0.0, 0.0, 0)
    done = env.ended
    while not done:
        interrupt.check()
        t_row = teacher.act(obs)
        teacher_acts = bool(rng.random() < beta)
        rows_allowed, tour_cost = decision_inputs(env, net.config)
        cloud, allowed = team_cloud(net, obs, tour_cost, rows_allowed)
        allowed = np.ones(cloud.n_frontier, dtype=bool) if allowed is None else allowed.copy()
        if t_row != WAIT:
            label = teacher_label(cloud, int(t_row), np.asarray(obs["points"]))
            allowed[label] = True  # the teacher's point is always choosable
        s_act = student_choice(net, cloud, allowed)
        if t_row != WAIT:
            ep.add_state(cloud, label, allowed, s_act)
        action = t_row if teacher_acts else obs_action(cloud, s_act)
        obs, _, term, trunc, info = env.step(action)
        ep.decisions += 1
        done = term or trunc
    ep.path_at_goal_m = info["makespan_m"]
    ep.path_m = float(info["path_length_m"])
    ep.explored = float(info["explored_ratio"])
    return ep


def _samples(eps: Sequence[Episode]) -> Dataset:
    ds = Dataset()
    for ep in eps:
        ds.add(ep)
    return ds


def extend(ds: Dataset, part: Dataset) -> None:
    """Append the labelled states of ``part`` to ``ds``."""
    ds.points += part.points
    ds.n_frontier += part.n_frontier
    ds.labels += part.labels
    ds.soft += part.soft
    ds.allowed += part.allowed


def _iteration_dir(out: Path, it: int) -> Path:
    return out / ITERATIONS_DIR / f"{it:03d}"


def committed_iterations(out: Path) -> int:
    """How many iterations ``out`` holds, in order from 0 (``iterations/NNN/`` with every file); an
    uncommitted ``NNN.tmp`` folder is not one."""
    n = 0
    while all((_iteration_dir(out, n) / name).is_file() for name in _ITERATION_FILES):
        n += 1
    return n


def _sync_outputs(out: Path, done: int) -> None:
    """``metrics.jsonl`` and ``dgcnn.safetensors`` (+ sidecar) of the ``done`` committed iterations."""
    lines = []
    for it in range(done):
        path = _iteration_dir(out, it) / "record.json"
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"{path} is damaged ({file_problem(path, exc)})") from exc
        lines.append(json.dumps(rec) + "\n")
    atomic_write_text(out / METRICS, "".join(lines))
    if done:
        last = _iteration_dir(out, done - 1)
        for name in ("dgcnn.safetensors", "dgcnn.json"):
            tmp = out / (name + ".tmp")
            shutil.copyfile(last / name, tmp)
            os.replace(tmp, out / name)


def _commit(out: Path, it: int, net: FrontierQNet, opt: Any, new: Dataset, rec: dict) -> None:
    """Write iteration ``it`` into ``iterations/NNN.tmp`` and rename it into place (the commit)."""
    final = _iteration_dir(out, it)
    tmp = final.with_name(final.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    save_policy_weights(net, tmp / "dgcnn.safetensors")
    torch.save(opt.state_dict(), tmp / "optimizer.pt")
    new.save(tmp / "samples.npz")
    atomic_write_text(tmp / "record.json", json.dumps(rec))
    os.replace(tmp, final)
    _sync_outputs(out, it + 1)


def _resume_state(
    out: Path, done: int, net_from: Path, config: TeamImitateConfig
) -> tuple[Any, Any, Dataset]:
    """(net, Adam, the aggregated dataset) after ``done`` committed iterations (a damaged file is one
    CheckpointError naming it)."""
    net = load_policy_weights(net_from)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    ds = Dataset()
    if done:
        last = _iteration_dir(out, done - 1) / "optimizer.pt"
        try:
            opt.load_state_dict(torch.load(last, weights_only=True))
        except Exception as exc:  # torch raises many error types
            raise CheckpointError(f"--resume: {last} is damaged ({file_problem(last, exc)})") from exc
        want = net.config.in_channels
        for it in range(done):
            path = _iteration_dir(out, it) / "samples.npz"
            try:
                part = Dataset.load(path)
            except Exception as exc:  # numpy raises many error types
                raise CheckpointError(f"--resume: {path} is damaged ({file_problem(path, exc)})") from exc
            if any(p.ndim != 2 or p.shape[1] != want for p in part.points):
                raise CheckpointError(f"--resume: {path} holds clouds the net does not read ({want} columns)")
            extend(ds, part)
    return net, opt, ds


def team_imitate(
    out: str | Path,
    maps: list[str] | None = None,
    init_weights: str | Path | None = None,
    config: TeamImitateConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    iterations: int | None = None,
    log: Callable[[str], None] = print,
) -> Path:
    """Run (or resume) team DAgger into ``out``; returns the path of the latest ``dgcnn.safetensors``.

    ``maps``: the training maps (default :func:`frontier4d.cli.train.default_train_maps`, the HouseExpo
    train split); ``init_weights``: a ``dgcnn`` checkpoint (default the shipped weights). With ``resume``
    the maps, weights, config and seed are those of ``out/config.json``; ``iterations`` changes the
    recorded total (extends a finished run)."""
    out = Path(out)
    folder = RunFolder(out, "team imitation run folder")
    if iterations is not None and not resume:
        raise ConfigError("iterations= extends a resumed run; a new run takes config.iterations")
    if resume:
        meta = folder.read_resume_record(
            CONFIG_JSON,
            "a team imitation run",
            {"config": dict, "seed": int, "maps": list, "init_weights": str},
            kind="team_imitate",
        )
        try:
            config = TeamImitateConfig.from_dict(meta["config"])
        except ConfigError as exc:
            raise CheckpointError(f"--resume: {out / CONFIG_JSON} holds a bad config ({exc})") from exc
        seed, maps, init = int(meta["seed"]), [str(m) for m in meta["maps"]], Path(meta["init_weights"])
        if iterations is not None and int(iterations) != config.iterations:
            config = replace(config, iterations=int(iterations)).validate()
            folder.write_record(CONFIG_JSON, {**meta, "config": asdict(config)}, newline=False)
    else:
        config = (config or TeamImitateConfig()).validate()
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
        folder.check_new(CONFIG_JSON, "pass --resume or another --out")
        if maps is None:
            maps = default_train_maps()
        if not maps:
            raise ConfigError("team imitation needs at least one training map")
        init = resolve_checkpoint(init_weights)
        load_policy_weights(init)  # a bad checkpoint fails before the folder exists
        folder.create()
        record = run_record("team_imitate", config, seed, maps, init)
        folder.write_record(CONFIG_JSON, record, newline=False)
    stale = out / ITERATIONS_DIR
    for tmp in stale.glob("*.tmp") if stale.is_dir() else ():
        shutil.rmtree(tmp)  # an iteration the run did not commit
    done = committed_iterations(out)
    _sync_outputs(out, done)
    net_from = _iteration_dir(out, done - 1) / "dgcnn.safetensors" if done else init
    net, opt, ds = _resume_state(out, done, net_from, config)
    env_config = config.env_config()
    for it in range(done, config.iterations):
        t0 = time.perf_counter()
        beta = config.beta0 * config.beta_decay**it
        net.eval()
        eps = [
            roll_team_episode(maps, env_config, net, config, beta, episode_seed(seed, it, e))
            for e in range(config.episodes_per_iter)
        ]
        t_roll = time.perf_counter() - t0
        new = _samples(eps)
        hits = [s == lab for ep in eps for s, lab in zip(ep.student, ep.labels, strict=True)]
        agree = float(np.mean(hits)) if hits else None
        extend(ds, new)
        rng = np.random.default_rng(episode_seed(seed, it, 0, DAGGER_SHUFFLE))
        torch.manual_seed(episode_seed(seed, it, 0, DAGGER_TORCH))
        loss = train_epochs(net, opt, ds, config, rng) if len(ds) else float("nan")
        rec = {
            "iteration": it,
            "beta": beta,
            "samples": len(ds),
            "new_samples": len(new),
            "agreement_before": agree,
            "loss": loss,
            "episode_makespan_m": [e.path_at_goal_m for e in eps],
            "episode_explored": [e.explored for e in eps],
            "episode_decisions": [e.decisions for e in eps],
            "rollout_s": t_roll,
            "total_s": time.perf_counter() - t0,
        }
        _commit(out, it, net, opt, new, rec)
        goal = [e.path_at_goal_m for e in eps if e.path_at_goal_m is not None]
        log(iteration_line(it, beta, len(ds), agree, loss, goal, len(eps), "makespan", rec["total_s"]))
    return out / FINAL_WEIGHTS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m frontier4d.learning.team_imitate",
        description="Team DAgger: teach team_dgcnn the team planner's choices (resumable run folder).",
    )
    p.add_argument("--out", required=True, help="the run folder")
    p.add_argument("--maps", nargs="+", default=None, help="training maps (default: HouseExpo train split)")
    p.add_argument("--init-weights", default=None, help="dgcnn checkpoint to start from (default: shipped)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--episodes", type=int, default=None, help="episodes per iteration")
    p.add_argument("--robots", default=None, help="team sizes an episode draws from, e.g. 2,3,4")
    p.add_argument("--teacher", default=None, choices=TEACHERS)
    for name in ("beta0", "beta_decay", "lr"):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=None)
    for name in ("epochs", "batch_size", "max_decisions"):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=int, default=None)
    return p


def _config_from_args(args: argparse.Namespace) -> TeamImitateConfig:
    given = {
        n: getattr(args, n)
        for n in ("teacher", "beta0", "beta_decay", "lr", "epochs", "batch_size", "max_decisions")
        if getattr(args, n) is not None
    }
    if args.iterations is not None:
        given["iterations"] = args.iterations
    if args.episodes is not None:
        given["episodes_per_iter"] = args.episodes
    if args.robots is not None:
        try:
            given["robots"] = [int(v) for v in str(args.robots).split(",")]
        except ValueError:
            raise ConfigError(f"--robots takes team sizes such as 2,3,4, got {args.robots!r}") from None
    return replace(TeamImitateConfig(), **given).validate()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.resume:
            fixed = [f for f in ("maps", "init_weights", "robots", "teacher", "episodes") if getattr(args, f)]
            if fixed:
                raise ConfigError(
                    f"--resume takes the run's recorded settings; drop --{fixed[0].replace('_', '-')}"
                )
            team_imitate(args.out, resume=True, iterations=args.iterations)
        else:
            team_imitate(args.out, args.maps, args.init_weights, _config_from_args(args), args.seed)
    except Frontier4DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
