"""A privileged *rollout* teacher over ``stour`` (the rollout algorithm, Bertsekas) and a resumable job that
collects its labels for distillation.

At each decision the candidates are the base policy's own choice followed by the next ``k - 1`` stops of
the ``stour`` tour in order of :func:`~frontier4d.planning.tours.tour_first_costs` (the length of the
shortest open tour that visits the stop first): the first stops of the ``k`` best tours. Each candidate
is tried on a deep copy of the environment (the same simulator state and the same laser-noise stream:
common random numbers) and the episode is finished there by the base policy; the teacher drives to the
candidate whose rollout reaches the exploration goal (95%) with the shortest total path, ties to the
earlier candidate (the base's choice first). A rollout is abandoned once its path exceeds the best so far
(it cannot win). The teacher reads the true map only through the simulator it copies: it is *privileged*,
a source of labels, not a fair competitor.

Because the simulator is deterministic given its state and noise stream, the base policy's rollout from
the state the teacher reaches is the rollout that won the previous decision; its total is carried over
rather than rolled again (``RolloutConfig.reuse_base``), and the teacher's path is never longer than the
base's from the same start (each decision keeps or shortens the predicted total).

The collection job (``python -m frontier4d.learning.rollout_teacher collect --maps ... --out DIR
--episodes N --seed S``) writes into a :class:`~frontier4d.runs.RunFolder`:

* ``rollout_run.json``: the settings (a resume must match them; ``--episodes`` may grow);
* ``episodes.csv``: per episode, the map, the teacher's and the base's path at the goal from the same
  start (paired), decisions and rollouts;
* ``episodes/NNNNN.npz``: the episode's labelled states in the DAgger dataset format
  (:class:`~frontier4d.learning.dagger.Dataset`, the clouds of the shipped ``dgcnn`` net's inputs, the
  label the teacher's choice); ``episodes/NNNNN_rollouts.npz``: per state, the candidates' compact labels,
  their rollout totals (m, ``inf`` when abandoned) and the path driven before the decision (m), the
  targets of a cost-to-go;
* ``timings.csv``: CPU and wall seconds per episode (the only file a resume does not reproduce).

:func:`~frontier4d.learning.rollout_data.merge_datasets` joins the episodes into one ``dataset.npz``
that ``frontier4d imitate`` reads as ``--set init_dataset=...``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import interrupt
from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv, path_at_goal_or_none
from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.evaluation.seeding import derived_seed
from frontier4d.learning.dagger import Dataset, Episode, teacher_label
from frontier4d.learning.rollout_data import (
    EPISODE_COLUMNS,
    TIMING_COLUMNS,
    episode_name,
    merge_datasets,
    stream_rows,
    summarize,
)
from frontier4d.maps import OccupancyMap, load_map
from frontier4d.nets import FrontierQNet
from frontier4d.nets.weights import load_policy_weights
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import tour_first_costs
from frontier4d.policies.dgcnn import cloud_and_mask, resolve_checkpoint
from frontier4d.policies.tour import SplitTourPolicy
from frontier4d.runs import RunFolder, atomic_savez, git_revision

ROLLOUT_EPISODES = 7
"""The :func:`~frontier4d.evaluation.seeding.derived_seed` stream of the collection's episode seeds."""

RUN_JSON = "rollout_run.json"


@dataclass(frozen=True)
class RolloutConfig:
    k: int = 3
    """Candidates per decision: the base policy's choice and the next ``k - 1`` stops of its tour."""
    prune: bool = True
    """Abandon a rollout once its path exceeds the best candidate's total so far."""
    reuse_base: bool = True
    """Carry the winning rollout's total over as the base candidate's total at the next decision
    (exact: the simulator is deterministic given its noise stream) instead of rolling it again. Only
    for rollouts to the end (``horizon`` 0): a truncated rollout's estimate is not carried."""
    horizon: int = 0
    """0: each rollout runs to the exploration goal. ``H > 0``: it runs ``H`` decisions (the
    candidate's and ``H - 1`` of the base's), and its total is the path driven plus the length of the
    base's open tour over the stops left then (:func:`tour_to_go`): the cost-to-go of the tour's own
    view, so one decision costs about ``k H`` decision-steps rather than ``k D / 2``."""
    gate: float | None = None
    """Roll out only the candidates whose first-visit tour length is at most ``(1 + gate)`` times the
    least (:func:`candidate_rows`); when that leaves the base's choice alone, the teacher takes it with no
    rollout. None: every one of the ``k`` candidates."""

    def validate(self) -> RolloutConfig:
        if isinstance(self.k, bool) or not isinstance(self.k, int) or self.k < 1:
            raise ConfigError(f"RolloutConfig.k must be an integer >= 1, got {self.k!r}")
        for name in ("prune", "reuse_base"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"RolloutConfig.{name} must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 0:
            raise ConfigError(f"RolloutConfig.horizon must be an integer >= 0, got {self.horizon!r}")
        if self.horizon > 0 and self.reuse_base:
            raise ConfigError("RolloutConfig.reuse_base needs horizon 0 (a truncated total is not carried)")
        g = self.gate
        if g is not None and (isinstance(g, bool) or not isinstance(g, int | float) or not 0 <= g < math.inf):
            raise ConfigError(f"RolloutConfig.gate must be a finite number >= 0 or None (no gate), got {g!r}")
        return self


@dataclass
class Decision:
    """One decision of the teacher: the candidate observation rows (the base's choice first), their
    rollout totals in metres (path at the goal; ``inf`` when abandoned or when the goal was not reached),
    the chosen row, and how many rollouts were run (the carried one not counted)."""

    rows: list[int]
    totals_m: list[float]
    row: int
    rollouts: int

    @property
    def best_m(self) -> float:
        return min(self.totals_m)


def base_policy() -> SplitTourPolicy:
    """The base policy the teacher improves on and finishes its rollouts with: ``stour``."""
    return SplitTourPolicy()


def _first_costs_of(env: ExploreEnv, base: SplitTourPolicy) -> tuple[np.ndarray, np.ndarray]:
    """``base``'s (stop rows, first-visit tour lengths in m) at the current state of ``env``."""
    u = env.unwrapped
    cfg = base.config
    closed = dead_end_groups(u.sim.belief, u.state, cfg) if cfg.filters_dead_ends else None
    prev_goal = u.last_goal_rc if cfg.commit_m > 0.0 else None
    return tour_first_costs(u.state, cfg, None, closed, prev_goal)


def candidate_rows(
    env: ExploreEnv, obs: dict[str, np.ndarray], base: SplitTourPolicy, k: int, gate: float | None = None
) -> list[int]:
    """Observation rows of the ``k`` candidates: ``base``'s choice, then the other stops of its tour by
    increasing first-visit tour length (:func:`~frontier4d.planning.tours.tour_first_costs`, stable),
    keeping only those within ``(1 + gate)`` times the least length (:attr:`RolloutConfig.gate`)."""
    base.reset(env)
    first = int(base.act(obs))
    if k == 1:
        return [first]
    reps, costs = _first_costs_of(env, base)
    limit = costs.min() * (1.0 + gate) if costs.size and gate is not None else math.inf
    rows = [first]
    for i in np.argsort(costs, kind="stable"):
        if len(rows) == k or costs[i] > limit:
            break
        if int(reps[i]) not in rows:
            rows.append(int(reps[i]))
    return rows


def tour_to_go(env: ExploreEnv, base: SplitTourPolicy) -> float:
    """The cost-to-go of a truncated rollout (m): the length of ``base``'s shortest open tour over the
    stops of the current state (0 with no frontier left; ``inf`` when no stop is reachable)."""
    if env.unwrapped.state.n_frontier == 0:
        return 0.0
    _, costs = _first_costs_of(env, base)
    return float(costs.min()) if costs.size else math.inf


def finish_with_base(
    env: ExploreEnv,
    obs: dict[str, np.ndarray],
    base: SplitTourPolicy,
    cap_m: float,
    decisions: int | None = None,
) -> float:
    """Path (m) at the exploration goal when ``base`` finishes the episode of ``env`` from here (a state
    that has not ended); ``inf`` when the episode ends without reaching it or the path exceeds ``cap_m``
    (pruned). With ``decisions``: after that many of the base's decisions, the path driven plus
    :func:`tour_to_go` instead (a truncated rollout)."""
    u = env.unwrapped
    base.reset(env)
    if u.state.n_frontier == 0:
        return math.inf
    done = 0
    while True:
        if u.sim.path_length_m > cap_m:
            return math.inf
        if decisions is not None and done == decisions:
            total = float(u.sim.path_length_m) + tour_to_go(env, base)
            return math.inf if total > cap_m else total
        done += 1
        obs, _, terminated, truncated, info = env.step(base.act(obs))
        if terminated or truncated:
            got = path_at_goal_or_none(info)
            return math.inf if got is None or got > cap_m else float(got)


def env_copy(env: ExploreEnv) -> ExploreEnv:
    """A deep copy of ``env`` (simulator, belief, frontier state, noise generator) sharing its current
    :class:`~frontier4d.maps.OccupancyMap` (read-only during an episode) rather than copying it."""
    shared = env.unwrapped.occ_map
    return copy.deepcopy(env, {} if shared is None else {id(shared): shared})


class RolloutTeacher:
    """The rollout teacher over ``stour`` (see the module docstring)."""

    def __init__(self, config: RolloutConfig | None = None) -> None:
        self.config = (config or RolloutConfig()).validate()
        self.base = base_policy()
        self._carried: float | None = None

    def reset(self) -> None:
        """Forget the carried total (call at the start of each episode)."""
        self._carried = None

    def decide(self, env: ExploreEnv, obs: dict[str, np.ndarray]) -> Decision:
        """The teacher's decision at the current state of ``env`` (which it does not step)."""
        cfg = self.config
        rows = candidate_rows(env, obs, self.base, cfg.k, cfg.gate)
        totals: list[float] = []
        best = math.inf
        run = 0
        for i, row in enumerate(rows):
            if i == 0 and self._carried is not None and cfg.reuse_base:
                total = self._carried
            elif i == 0 and len(rows) == 1:
                total = math.nan  # nothing to compare: no rollout
            else:
                trial = env_copy(env)
                o, _, term, trunc, info = trial.step(row)
                if term or trunc:
                    got = path_at_goal_or_none(info)
                    total = math.inf if got is None else float(got)
                else:
                    cap = best if cfg.prune else math.inf
                    total = finish_with_base(
                        trial, o, self.base, cap, cfg.horizon - 1 if cfg.horizon else None
                    )
                run += 1
            totals.append(total)
            if total < best:
                best = total
        pick = int(np.argmin([math.inf if math.isnan(t) else t for t in totals])) if len(rows) > 1 else 0
        # the winner's rollout is the base's continuation from the state the teacher drives to
        exact = cfg.horizon == 0 and math.isfinite(totals[pick])
        self._carried = totals[pick] if exact else None
        return Decision(rows, totals, rows[pick], run)


@dataclass
class TeacherEpisode:
    """An episode the rollout teacher drove: its path at the goal (m, None when not reached), the
    labelled states in DAgger's format and per decision its candidates (compact labels), their totals
    and the path driven before it."""

    path_at_goal_m: float | None
    episode: Episode
    candidates: list[np.ndarray]
    totals_m: list[np.ndarray]
    path_before_m: list[float]
    rollouts: int
    first_base_m: float | None
    """The base candidate's total at the first decision that rolled it: the base policy's own path from
    this start (a check of the paired base episode)."""


def teacher_episode(
    env: ExploreEnv,
    seed: int,
    teacher: RolloutTeacher,
    net: FrontierQNet | None = None,
    max_decisions: int = 600,
) -> TeacherEpisode:
    """Reset ``env`` with ``seed`` and let ``teacher`` drive it to the end; with ``net``, label each state
    as :func:`~frontier4d.learning.dagger.roll_episode` does (the net's compact cloud with its inputs read
    off the env, the dead-end mask, the teacher's row as a one-hot label)."""
    obs, info = env.reset(seed=seed)
    teacher.reset()
    ep = Episode([], [], [], [], [], [], None, 0.0, 0.0, 0)
    out = TeacherEpisode(None, ep, [], [], [], 0, None)
    for _ in range(max_decisions):
        interrupt.check()
        u = env.unwrapped
        if u.state.n_frontier == 0:
            break
        d = teacher.decide(env, obs)
        out.rollouts += d.rollouts
        if out.first_base_m is None and len(d.rows) > 1:
            out.first_base_m = d.totals_m[0]
        if net is not None:
            cloud, allowed = cloud_and_mask(net, obs, env, net.config)
            obs_pts = np.asarray(obs["points"])
            labels = np.array([teacher_label(cloud, r, obs_pts) for r in d.rows], dtype=np.int64)
            label = int(labels[d.rows.index(d.row)])
            if allowed is None:
                allowed = np.ones(cloud.n_frontier, dtype=bool)
            allowed[label] = True  # the teacher's point is always choosable
            ep.add_state(cloud, label, allowed, label)
            out.candidates.append(labels)
        out.totals_m.append(np.array(d.totals_m, dtype=np.float64))
        out.path_before_m.append(float(u.sim.path_length_m))
        ep.decisions += 1
        obs, _, term, trunc, info = env.step(d.row)
        if term or trunc:
            break
    goal_m = path_at_goal_or_none(info)
    ep.path_at_goal_m, out.path_at_goal_m = goal_m, goal_m
    ep.path_m, ep.explored = float(info["path_length_m"]), float(info["explored_ratio"])
    return out


def base_episode(env: ExploreEnv, seed: int) -> float | None:
    """The base policy's path (m) at the goal from the reset of ``env`` with ``seed`` (None: not reached)."""
    obs, _ = env.reset(seed=seed)
    got = finish_with_base(env, obs, base_policy(), math.inf)
    return None if math.isinf(got) else got


# ---------------------------------------------------------------------------------------- collection


def _fmt(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else repr(round(float(v), 6))


def collect(
    out: str | Path,
    maps: Sequence[str],
    episodes: int,
    seed: int = 0,
    config: RolloutConfig | None = None,
    weights: str | Path | None = None,
    env_config: EnvConfig | None = None,
    log: Any = print,
) -> Path:
    """Collect (or resume collecting) ``episodes`` teacher episodes into ``out`` (see the module
    docstring); episode ``e`` has the seed ``s = derived_seed(seed, ROLLOUT_EPISODES, e)``, the map
    ``maps[default_rng(s).integers(len(maps))]`` and the reset seed ``s``. Resuming reruns only the
    episodes ``episodes.csv`` does not hold, with identical results. Returns the folder."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"--episodes must be an integer >= 1, got {episodes!r}")
    if not maps:
        raise ConfigError("collect needs at least one map (--maps)")
    config = (config or RolloutConfig()).validate()
    env_config = env_config or dataclasses.replace(EnvConfig(), max_points=32768)
    wpath = resolve_checkpoint(weights)
    net = load_policy_weights(wpath)  # a bad checkpoint fails before the folder is made
    # so does a bad map spec: every map is loaded (once) before the folder is made
    loaded: dict[str, OccupancyMap] = {
        str(m): load_map(str(m), meter2pixel=env_config.sim.meter2pixel) for m in dict.fromkeys(maps)
    }
    folder = RunFolder(out, "rollout collection folder").create()
    record = {
        "kind": "rollout_teacher",
        "maps": [str(m) for m in maps],
        "seed": int(seed),
        "config": dataclasses.asdict(config),
        "env_config": dataclasses.asdict(env_config),
        "weights": str(wpath),
        "base": base_policy().name,
    }
    folder.resume_record(RUN_JSON, record, keys=("kind", "maps", "seed", "config", "env_config", "weights"))
    folder.write_record(RUN_JSON, {**record, "episodes": episodes, "git_revision": git_revision()})
    (folder.path / "episodes").mkdir(exist_ok=True)
    done = len(stream_rows(folder.file("episodes.csv"), EPISODE_COLUMNS, repair=True))
    n_timed = len(stream_rows(folder.file("timings.csv"), TIMING_COLUMNS, repair=True))
    if done < episodes:
        log(f"collecting episodes {done}..{episodes - 1} into {folder.path}")
    teacher = RolloutTeacher(config)
    with (
        folder.append_csv("episodes.csv", EPISODE_COLUMNS) as rows,
        folder.append_csv("timings.csv", TIMING_COLUMNS) as timings,
    ):
        for e in range(done, episodes):
            s = derived_seed(seed, ROLLOUT_EPISODES, e)
            spec = str(maps[int(np.random.default_rng(s).integers(len(maps)))])
            env = ExploreEnv(maps=[loaded[spec]], config=env_config)  # one map: cheap copies
            c0, w0 = time.process_time(), time.perf_counter()
            base_m = base_episode(env, s)
            c1 = time.process_time()
            got = teacher_episode(env, s, teacher, net, max_decisions=env_config.max_decisions)
            cpu, wall = time.process_time() - c1, time.perf_counter() - w0
            name = episode_name(e)
            ds = Dataset()
            ds.add(got.episode)
            ds.save(folder.path / "episodes" / f"{name}.npz")
            _save_rollouts(folder.path / "episodes" / f"{name}_rollouts.npz", got)
            t_m = got.path_at_goal_m
            ratio = t_m / base_m if t_m is not None and base_m else None
            if e >= n_timed:
                timings.write_cells([e, _fmt(cpu), _fmt(wall), _fmt(c1 - c0)])
            rows.write_cells(
                [
                    e,
                    s,
                    spec,
                    _fmt(t_m),
                    _fmt(base_m),
                    _fmt(ratio),
                    got.episode.decisions,
                    got.rollouts,
                    _fmt(got.first_base_m),
                ]
            )
            log(
                f"episode {e}: teacher {_fmt(t_m) or '-'} m, {base_policy().name} {_fmt(base_m) or '-'} m, "
                f"{got.episode.decisions} decisions, {got.rollouts} rollouts, {cpu:.0f} s CPU"
            )
    return folder.path


def _save_rollouts(path: Path, got: TeacherEpisode) -> None:
    lengths = np.array([len(c) for c in got.totals_m], dtype=np.int64)
    atomic_savez(
        path,
        lengths=lengths,
        candidates=np.concatenate(got.candidates) if got.candidates else np.zeros(0, np.int64),
        totals_m=np.concatenate(got.totals_m) if got.totals_m else np.zeros(0),
        path_before_m=np.array(got.path_before_m, dtype=np.float64),
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m frontier4d.learning.rollout_teacher", description=__doc__
    )
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="collect (or resume) rollout-teacher episodes")
    c.add_argument("--maps", nargs="+", required=True, help="map specs (one drawn per episode)")
    c.add_argument("--out", required=True, help="the collection folder (resumed when it holds one)")
    c.add_argument("--episodes", type=int, required=True)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--k", type=int, default=RolloutConfig.k, help="candidates per decision")
    c.add_argument("--no-prune", action="store_true", help="roll every candidate to the end")
    c.add_argument(
        "--horizon",
        type=int,
        default=0,
        help="decisions per rollout, then the tour's cost-to-go (0: to the end)",
    )
    c.add_argument(
        "--gate", type=float, default=None, help="roll only candidates within (1 + GATE) x the least tour"
    )
    c.add_argument("--weights", default=None, help="the net whose inputs the labelled clouds carry")
    s = sub.add_parser("summary", help="paired teacher / base ratio of a collection folder")
    s.add_argument("folder")
    m = sub.add_parser("merge", help="join collections' labelled states into one DAgger dataset.npz")
    m.add_argument("folder", nargs="+", help="collection folders, then the dataset.npz to write")
    m.add_argument(
        "--departures-times", type=int, default=1, help="write each state where the teacher departed N times"
    )
    m.add_argument(
        "--soft-tau-m",
        type=float,
        default=0.0,
        help="label with exp(-(T - min T) / TAU) over the rollout totals",
    )
    args = parser.parse_args(argv)
    try:
        if args.command == "collect":
            cfg = RolloutConfig(
                k=args.k,
                prune=not args.no_prune,
                reuse_base=args.horizon == 0,
                horizon=args.horizon,
                gate=args.gate,
            )
            collect(args.out, args.maps, args.episodes, args.seed, cfg, args.weights)
        elif args.command == "summary":
            got = summarize(args.folder)
            print(
                f"{int(got['paired'])} of {int(got['episodes'])} episodes paired: teacher / base "
                f"{got['mean_ratio']:.4f} (s.e. {got['se']:.4f}), {got['cpu_s_per_episode']:.1f} s CPU each, "
                f"the teacher departs from the base in {100 * got['departure_fraction']:.1f}% of decisions"
            )
        else:
            if len(args.folder) < 2:
                raise ConfigError(
                    "merge takes one or more collection folders and then the dataset.npz to write"
                )
            *folders, dest = args.folder
            n = merge_datasets(folders, dest, args.departures_times, args.soft_tau_m)
            print(f"{n} states written to {dest}")
    except Frontier4DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
