"""Teach the frontier Q-network the ``tour`` teacher's choices with DAgger (Ross et al. 2011).

Double DQN on a CPU learns little more than greedy in the hours it has (issue 5: 1.01-1.02x greedy's
path). The tour teacher (:mod:`frontier4d.agents.tour`) explores about 0.9x greedy's path on the train
maps, so the net is taught to copy it instead:

* **Data.** Iteration ``i`` rolls ``episodes_per_iter`` episodes on the train maps. At every decision the
  state is stored as the net sees it (the compact, voxel-down-sampled cloud) with the teacher's choice as
  its label: the compact frontier row of the teacher's cell (or the one nearest to it when voxel
  down-sampling dropped that cell). The episode follows the teacher with probability
  ``beta_i = beta0 * beta_decay^i`` at every decision and the net otherwise, so later iterations label
  the states the net itself reaches (DAgger), not only the teacher's.
* **Loss.** Cross-entropy of the softmax over each cloud's frontier Q-values against the label, over the
  whole aggregated dataset, ``epochs`` passes per iteration with Adam. The output stays one score per
  frontier point and the policy is still ``argmax_f Q(X_t, f)``, so the result loads and runs as the
  ``dgcnn`` policy; the scores are then logits of the teacher's choice rather than returns.
  ``soft_tau_m > 0`` replaces the one-hot label by a distribution over all the tour's stops.
* **Teacher.** The tour of ``ImitateConfig.tour``; with ``hidden_min_cells > 0`` it is the privileged
  ``ptour``, which skips the frontier groups that hide no free space in the true map. The student never
  sees the true map: it learns to guess, from the shape of its own observation, what the teacher knows.
* **Input.** ``group_feature`` trains a net that also reads each point's frontier-group size (a fifth
  channel, ``NetConfig.group_feature``); without it the net cannot tell a sliver from an opening, which
  is most of what the teacher's choice depends on. The shipped weights are such a net.
* **Run folder** (``--out RUN``): ``config.json``, ``metrics.jsonl`` (per iteration: samples, episode
  paths, the net's agreement with the teacher on the iteration's new states before it trains on them,
  loss, times), ``dataset.npz`` (every labelled state), ``dgcnn.safetensors`` (+ ``.json`` sidecar) and
  ``optimizer.pt`` after each iteration (staged in ``next_iteration/`` and committed by ``progress.json``,
  so a run killed at any point resumes as if it had not been), and ``learning_curve.png``
  (:func:`frontier4d.viz.training.plot_imitation_curve`). ``resume`` continues after the last finished
  iteration; with ``iterations=N`` (``--resume --set iterations=N``) it extends a finished run.

Every random choice comes from ``seed``: episode ``e`` of iteration ``i`` resets with
``seed * 1_000_003 + i * 1_000 + e`` and draws its mixture coin from the same number.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d import interrupt
from frontier4d.agents.deadends import dead_end_groups
from frontier4d.agents.dgcnn import channel_tour_config, decision_inputs, masked_scores, state_decision_inputs
from frontier4d.agents.dqn import (
    _atomic_write_text,
    _file_problem,
    git_revision,
    load_policy_weights,
    save_policy_weights,
)
from frontier4d.agents.tour import (
    TourConfig,
    choose_tour_row,
    env_hidden_areas,
    tour_costs_and_choice,
    tour_first_costs,
)
from frontier4d.config import EnvConfig, check_fields, check_int
from frontier4d.env import path_at_goal_or_none
from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.nets import FrontierQNet, obs_action


@dataclass
class ImitateConfig:
    iterations: int = 6
    """DAgger iterations (data collection + training each)."""
    episodes_per_iter: int = 12
    """Episodes rolled per iteration."""
    beta0: float = 1.0
    """Probability that the teacher acts, iteration 0."""
    beta_decay: float = 0.5
    """beta_i = beta0 * beta_decay ** i."""
    epochs: int = 4
    """Passes over the aggregated dataset per iteration."""
    batch_size: int = 32
    lr: float = 3e-4
    max_decisions: int = 600
    """Decisions per collected episode at most (a lost student is cut off)."""
    max_points: int = 32768
    """``EnvConfig.max_points`` of the collection episodes: the cloud of a large generated building
    outgrows the default 8,192 (only the valid rows are stored, so this costs nothing on small maps)."""
    workers: int = 1
    """Processes that roll episodes (training stays in the main process)."""
    tour: dict = field(default_factory=lambda: asdict(TourConfig()))
    """The teacher's :class:`~frontier4d.agents.tour.TourConfig`. With ``hidden_min_cells > 0`` it is the
    privileged ``ptour`` teacher (it reads the true map; the student still sees only its observation),
    e.g. ``--set 'tour={"hidden_min_cells": 256}'``."""
    soft_tau_m: float = 0.0
    """0: the label is the teacher's choice (one-hot). > 0: a soft label over every stop the tour
    considers, ``p_i ~ exp(-(C_i - min C) / soft_tau_m)`` with ``C_i`` the length of the shortest open tour
    that visits stop ``i`` first (:func:`~frontier4d.agents.tour.tour_first_costs`): the teacher's ranking
    of all its candidates, not only its pick. The teacher then acts on ``argmin C``."""
    init_dataset: str = ""
    """Optional ``dataset.npz`` of an earlier run to start the aggregated dataset from (its clouds must
    have this net's input channels), e.g. to continue a run with another label rule."""
    group_feature: bool = False
    """Train a net with the group-size input channel (``NetConfig.group_feature``). Initial weights
    without it are widened by :func:`with_group_channel` (the new channel starts at weight 0, so the net
    starts out acting exactly as the initial weights do)."""
    tour_feature: bool = False
    """Train a net with the tour input channel (``NetConfig.tour_feature``: the ``dtour`` cost of
    visiting each point's group first). Initial weights without it are widened the same way, its
    channel at weight 0. With a privileged teacher (``hidden_min_cells``) the net learns where that
    teacher departs from the fair tour it is shown."""
    tour_prior: float = 0.0
    """When the tour channel is new to the initial weights: the starting value of its learned skip
    weight (``NetConfig.tour_prior``); e.g. 8 starts the net out choosing the groups the fair tour
    chooses."""
    tour_commit_m: float = 0.0
    """> 0: the student's tour channel commits that many metres to the previous goal
    (``NetConfig.tour_commit_m``; one value per row). Give the teacher the same ``tour.commit_m``, so
    that the channel is the teacher's own tour."""
    tour_split_m: float = 0.0
    """> 0: the student's tour channel cuts the frontier groups into pieces of at most that many metres
    (``NetConfig.tour_split_m``; the ``stour`` channel). Give the teacher the same ``tour.split_m``."""
    dead_ends: bool = False
    """Train a net that chooses only among the frontier rows the fair dead-end rules keep
    (``NetConfig.dead_ends``, :func:`~frontier4d.agents.deadends.env_allowed_rows`): the student acts
    on the masked scores and the softmax of its loss runs over the kept rows only."""

    def validate(self) -> ImitateConfig:
        for name in (
            "iterations",
            "episodes_per_iter",
            "epochs",
            "batch_size",
            "max_decisions",
            "max_points",
            "workers",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"ImitateConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("beta0", "beta_decay"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ConfigError(f"ImitateConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if not self.lr > 0:
            raise ConfigError(f"ImitateConfig.lr must be > 0, got {self.lr}")
        if not np.isfinite(self.tour_prior):
            raise ConfigError(f"ImitateConfig.tour_prior must be a finite number, got {self.tour_prior}")
        if not (np.isfinite(self.tour_commit_m) and self.tour_commit_m >= 0):
            raise ConfigError(f"ImitateConfig.tour_commit_m must be >= 0, got {self.tour_commit_m}")
        if not (np.isfinite(self.tour_split_m) and self.tour_split_m >= 0):
            raise ConfigError(f"ImitateConfig.tour_split_m must be >= 0, got {self.tour_split_m}")
        if not (np.isfinite(self.soft_tau_m) and self.soft_tau_m >= 0):
            raise ConfigError(f"ImitateConfig.soft_tau_m must be >= 0, got {self.soft_tau_m}")
        check_fields(TourConfig, self.tour)  # an unknown key is named, not a TypeError of __init__
        TourConfig(**self.tour).validate()
        return self


def with_input_channels(
    net: FrontierQNet, group_feature: bool = False, tour_feature: bool = False, tour_prior: float = 0.0
) -> FrontierQNet:
    """A copy of ``net`` that also reads the group channel (``NetConfig.group_feature``) and/or the tour
    channel (``NetConfig.tour_feature``) when asked: the first EdgeConv gains an input column of zero
    weight for each new channel, at its place in the column order, and a new tour channel's skip weight
    starts at ``tour_prior`` (``NetConfig.tour_prior``). With ``tour_prior = 0`` the copy acts exactly as
    ``net`` does. A net that already reads what is asked is returned as is (a flag left False never
    removes a channel)."""
    cfg = net.config
    new_tour = tour_feature and not cfg.tour_feature
    want = replace(
        cfg,
        group_feature=cfg.group_feature or group_feature,
        tour_feature=cfg.tour_feature or tour_feature,
        tour_prior=float(tour_prior) if new_tour else cfg.tour_prior,
    )
    if want == cfg:
        return net
    wide = FrontierQNet(want)
    state = {k: v.clone() for k, v in net.state_dict().items()}
    w = state["edge_convs.0.lin.weight"]  # [out, 2 * C]: [W1 (x_i) | W2 (x_j - x_i)]
    c = cfg.in_channels
    zero = torch.zeros((w.shape[0], 1), dtype=w.dtype)

    def widen(half: torch.Tensor) -> torch.Tensor:
        cols = [half[:, :4]]
        at = 4
        for old, new in ((cfg.group_feature, want.group_feature), (cfg.tour_feature, want.tour_feature)):
            if old:
                cols.append(half[:, at : at + 1])
                at += 1
            elif new:
                cols.append(zero)
        return torch.cat(cols, dim=1)

    state["edge_convs.0.lin.weight"] = torch.cat([widen(w[:, :c]), widen(w[:, c:])], dim=1)
    if new_tour:
        state["tour_weight"] = torch.tensor(float(tour_prior), dtype=w.dtype)
    wide.load_state_dict(state)
    wide.eval()
    return wide


def with_group_channel(net: FrontierQNet) -> FrontierQNet:
    """:func:`with_input_channels` with the group channel."""
    return with_input_channels(net, group_feature=True)


def _start_net(weights: str | Path, config: ImitateConfig) -> FrontierQNet:
    """The net a run starts (or resumes) from: ``weights``, widened to the channels ``config`` asks, and
    marked ``NetConfig.dead_ends`` / ``tour_commit_m`` / ``tour_split_m`` when ``config`` sets them."""
    net = load_policy_weights(weights)
    net = with_input_channels(net, config.group_feature, config.tour_feature, config.tour_prior)
    marks = {}
    if config.dead_ends and not net.config.dead_ends:
        marks["dead_ends"] = True
    if config.tour_commit_m > 0 and net.config.tour_commit_m != config.tour_commit_m:
        if not net.config.tour_feature:
            raise ConfigError("ImitateConfig.tour_commit_m needs the tour channel (tour_feature=true)")
        marks["tour_commit_m"] = float(config.tour_commit_m)
    if config.tour_split_m > 0 and net.config.tour_split_m != config.tour_split_m:
        if not net.config.tour_feature:
            raise ConfigError("ImitateConfig.tour_split_m needs the tour channel (tour_feature=true)")
        marks["tour_split_m"] = float(config.tour_split_m)
    if marks:
        marked = FrontierQNet(replace(net.config, **marks))
        marked.load_state_dict(net.state_dict())
        net = marked.eval()
    return net


def episode_seed(seed: int, iteration: int, episode: int) -> int:
    return int(seed) * 1_000_003 + int(iteration) * 1_000 + int(episode)


def teacher_label(cloud: Any, obs_row: int, obs_points: np.ndarray) -> int:
    """Compact frontier index of observation row ``obs_row``, else the compact frontier point nearest it."""
    nf = cloud.n_frontier
    hit = np.flatnonzero(cloud.rows[:nf] == obs_row)
    if hit.size:
        return int(hit[0])
    d2 = ((cloud.points[:nf, :2] - obs_points[obs_row, :2]) ** 2).sum(axis=1)
    return int(np.argmin(d2))


@dataclass
class Episode:
    points: list[np.ndarray]
    n_frontier: list[int]
    labels: list[int]
    student: list[int]
    """The net's argmax at each stored state (asked whoever acts, for the agreement metric)."""
    soft: list[tuple[np.ndarray, np.ndarray]]
    """Per state, (compact frontier rows, probabilities) of the label distribution."""
    allowed: list[np.ndarray]
    """Per state, ``bool [n_frontier]``: the compact frontier rows the student may choose (all of them
    unless ``NetConfig.dead_ends``)."""
    path_at_goal_m: float | None
    path_m: float
    explored: float
    decisions: int


def roll_episode(
    maps: list[str],
    env_config: EnvConfig,
    net: FrontierQNet,
    tour: TourConfig,
    beta: float,
    seed: int,
    max_decisions: int,
    soft_tau_m: float = 0.0,
) -> Episode:
    """One DAgger episode: teacher with probability ``beta`` per decision, else the net's argmax."""
    from frontier4d.env import ExploreEnv

    env = ExploreEnv(maps=maps, config=env_config)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    ep = Episode([], [], [], [], [], [], None, 0.0, 0.0, 0)
    shared = tour == channel_tour_config(net.config) and soft_tau_m == 0
    for _ in range(max_decisions):
        interrupt.check()  # a Ctrl-C swallowed during the last decision stops the run here
        state = env.unwrapped.state
        if state.n_frontier == 0:
            break
        belief = env.unwrapped.sim.belief
        closed = dead_end_groups(belief, state, tour) if tour.filters_dead_ends else None
        prev_goal = env.unwrapped.last_goal_rc if tour.commit_m > 0 else None
        if shared:
            # the student's mask and tour channel come from this very tour: one pass for both
            cost_rows, t_row = tour_costs_and_choice(state, tour, closed, prev_goal)
            rows_allowed, tour_cost = state_decision_inputs(
                belief, state, net.config, None, closed, cost_rows
            )
        else:
            rows_allowed, tour_cost = decision_inputs(env, net.config)
        cloud = net.cloud_from_obs(obs if tour_cost is None else {**obs, "tour_cost": tour_cost})
        obs_pts = np.asarray(obs["points"])
        hidden = env_hidden_areas(env) if tour.privileged else None
        soft = None
        if soft_tau_m > 0:
            t_row, soft = soft_teacher(state, cloud, obs_pts, tour, soft_tau_m, hidden, closed, prev_goal)
        elif not shared:
            t_row = choose_tour_row(state, tour, hidden, closed, prev_goal)
        label = teacher_label(cloud, t_row, obs_pts)
        ep.soft.append(soft if soft is not None else (np.array([label]), np.array([1.0])))
        allowed = np.ones(cloud.n_frontier, dtype=bool)
        if rows_allowed is not None:
            allowed = rows_allowed[cloud.rows[: cloud.n_frontier]]
            allowed[ep.soft[-1][0]] = True  # the teacher's points are always choosable
        with torch.no_grad():
            q = net.forward_packed(net.pack([cloud])).numpy()
        s_act = int(np.argmax(masked_scores(q, allowed)))
        ep.allowed.append(allowed)
        ep.points.append(cloud.points.copy())
        ep.n_frontier.append(cloud.n_frontier)
        ep.labels.append(label)
        ep.student.append(s_act)
        action = t_row if rng.random() < beta else obs_action(cloud, s_act)
        obs, _, term, trunc, info = env.step(action)
        ep.decisions += 1
        if term or trunc:
            break
    ep.path_at_goal_m = path_at_goal_or_none(info)
    ep.path_m = float(info["path_length_m"])
    ep.explored = float(info["explored_ratio"])
    return ep


def soft_teacher(
    state: Any,
    cloud: Any,
    obs_points: np.ndarray,
    tour: TourConfig,
    tau_m: float,
    hidden: np.ndarray | None = None,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> tuple[int, tuple[np.ndarray, np.ndarray]]:
    """(the teacher's observation row: the stop of least first-visit tour length, (compact rows,
    probabilities) of its soft label); ``hidden``, ``closed`` and ``prev_goal`` as in
    :func:`~frontier4d.agents.tour.tour_stops`."""
    reps, costs = tour_first_costs(state, tour, hidden, closed, prev_goal)
    logits = -(costs - costs.min()) / tau_m
    prob = np.exp(logits - logits.max())
    prob /= prob.sum()
    rows = np.array([teacher_label(cloud, int(r), obs_points) for r in reps], dtype=np.int64)
    uniq, inv = np.unique(rows, return_inverse=True)  # two stops in one voxel share their mass
    return int(reps[int(np.argmin(costs))]), (uniq, np.bincount(inv, weights=prob))


def _ray_rollout_pool(maps: list, env_config: EnvConfig, n_actors: int) -> Any:
    """Ray actors that roll DAgger episodes, each holding the training maps, loaded here once (the env
    would load the same specs the same way, so the episodes are those of a local run)."""
    from frontier4d.eval.ray_pool import ActorPool
    from frontier4d.maps import OccupancyMap, load_map

    m2p = env_config.sim.meter2pixel
    loaded = tuple(m if isinstance(m, OccupancyMap) else load_map(m, meter2pixel=m2p) for m in maps)
    return ActorPool(loaded, n_actors)


def _ray_roll(maps: tuple, job: tuple, weights: tuple[bytes, str]) -> Episode:
    """One rollout job in a Ray actor: ``job`` is a local job without its map list, ``weights`` the
    iteration's ``.safetensors`` bytes and sidecar text (the file may not exist on this machine)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "dgcnn.safetensors"
        path.write_bytes(weights[0])
        path.with_suffix(".json").write_text(weights[1])
        return _worker_roll((list(maps), job[1], path, *job[3:]))  # the local worker's job, here


def _rollouts_on_ray(pool: Any, jobs: list[tuple], src: Path) -> list[Episode]:
    """The jobs' episodes, in job order, rolled on ``pool`` with the weights in ``src``."""
    weights = (src.read_bytes(), src.with_suffix(".json").read_text())
    eps: list[Any] = [None] * len(jobs)
    for i, ep in pool.stream(_ray_roll, [(None, *j[1:]) for j in jobs], extra=(weights,)):
        eps[i] = copy.deepcopy(ep)  # own, writable arrays, not read-only views of Ray's object store
    return eps


_STAGE_DIR = "next_iteration"
"""Where an iteration's weights, optimizer state, dataset and metrics record are written before
``progress.json`` commits them (see :func:`_commit_iteration`)."""
_STAGED_FILES = ("dgcnn.safetensors", "dgcnn.json", "optimizer.pt", "dataset.npz")


def _commit_iteration(
    out: Path, net: FrontierQNet, opt: torch.optim.Optimizer, ds: Dataset, rec: dict
) -> None:
    """Save iteration ``rec["iteration"]`` so that a kill at any point resumes as if it had not happened.

    Everything is first written to ``out/next_iteration/`` (the metrics record last); replacing
    ``progress.json`` is the commit; then the files are moved into place and the record written to
    ``metrics.jsonl`` (:func:`_finish_commit`, which a resume repeats). Until the commit, ``out`` holds
    the previous iteration's state untouched, which is what a resumed run starts this iteration from."""
    stage = out / _STAGE_DIR
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    save_policy_weights(net, stage / "dgcnn.safetensors")
    torch.save(opt.state_dict(), stage / "optimizer.pt")
    ds.save(stage / "dataset.npz")
    _atomic_write_text(stage / "record.json", json.dumps(rec))
    _atomic_write_text(out / "progress.json", json.dumps({"iterations_done": int(rec["iteration"]) + 1}))
    _finish_commit(out)


def iterations_done(out: Path) -> int:
    """The finished iterations ``out/progress.json`` records (0 without one); CheckpointError naming the
    file when it is damaged."""
    progress = out / "progress.json"
    if not progress.is_file():
        return 0
    try:
        data = json.loads(progress.read_text())
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        done = data["iterations_done"]
        if not isinstance(done, int) or isinstance(done, bool) or done < 0:
            raise ValueError(f"iterations_done is {done!r}, expected a count")
        return done
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = "no key 'iterations_done'" if isinstance(exc, KeyError) else _file_problem(progress, exc)
        raise CheckpointError(
            f'--resume: {progress} is damaged ({why}); write {{"iterations_done": N}} into it, N = the '
            f"iterations {out / 'metrics.jsonl'} records (one line each), or start a new run in another --out"
        ) from exc


def _read_run_config(cfg_path: Path) -> tuple[dict, ImitateConfig]:
    """``config.json`` of an imitation run for ``resume`` and its config; CheckpointError naming it."""
    try:
        meta = json.loads(cfg_path.read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"--resume: {cfg_path} is unreadable ({_file_problem(cfg_path, exc)})") from exc
    if not isinstance(meta, dict) or meta.get("kind") != "imitate":
        kind = meta.get("kind") if isinstance(meta, dict) else None
        raise CheckpointError(f"--resume: {cfg_path} is not an imitation run (kind {kind!r})")
    want = {"config": dict, "seed": int, "maps": list, "init_weights": str}
    bad = [k for k, t in want.items() if not isinstance(meta.get(k), t) or isinstance(meta.get(k), bool)]
    if not bad and not all(isinstance(m, str) for m in meta["maps"]):
        bad = ["maps"]
    if bad:
        what = ", ".join(bad)
        raise CheckpointError(f"--resume: {cfg_path} is not an imitation run config (bad or missing {what})")
    try:
        config = ImitateConfig(**meta["config"]).validate()
    except (TypeError, ConfigError) as exc:
        raise CheckpointError(f"--resume: {cfg_path} holds a bad imitation config ({exc})") from exc
    return meta, config


def _resume_part(out: Path, name: str, read: Callable[[Path], Any]) -> Any:
    """``read(out / name)`` of a file a resumed run needs; any failure (missing, empty, torn, foreign: the
    file readers raise many error types) is one CheckpointError naming the file and what to do."""
    try:
        return read(out / name)
    except ConfigError:  # the run's config does not fit its files: that error says so
        raise
    except Exception as exc:  # torch, numpy and safetensors raise their own error types
        keep = [f"--init-weights {out / 'dgcnn.safetensors'}"] if name != "dgcnn.safetensors" else []
        if name != "dataset.npz":
            keep.append(f"--set init_dataset={out / 'dataset.npz'}")
        why = _file_problem(out / name, exc)
        raise CheckpointError(
            f"--resume: {out / name} is damaged ({why}): the run cannot be resumed; start a new run in "
            f"another --out (with {' and '.join(keep)} to keep what it learnt)"
        ) from exc


def _load_run_dataset(path: Path, net: FrontierQNet) -> Dataset:
    """A resumed run's ``dataset.npz``, checked to be consistent and of the net's input channels."""
    ds = Dataset.load(path)
    n = len(ds.labels)
    if not len(ds.points) == len(ds.n_frontier) == len(ds.soft) == len(ds.allowed) == n:
        raise ValueError("its arrays do not agree in length")
    want = net.config.in_channels
    for p, nf, lab, allowed in zip(ds.points, ds.n_frontier, ds.labels, ds.allowed, strict=True):
        if p.ndim != 2 or p.shape[1] != want:
            raise ValueError(f"it holds clouds of shape {p.shape}, the net reads {want} columns")
        if not 0 <= lab < nf <= len(p) or len(allowed) != nf:
            raise ValueError("its labels do not fit its clouds")
    return ds


def _finish_commit(out: Path) -> None:
    """Put a staged iteration in place if ``progress.json`` committed it, else drop it (idempotent)."""
    stage = out / _STAGE_DIR
    if not stage.is_dir():
        return
    done = iterations_done(out)
    record = stage / "record.json"
    rec = None
    if record.is_file():
        try:
            rec = json.loads(record.read_text())
            if not isinstance(rec, dict) or not isinstance(rec.get("iteration"), int):
                raise ValueError("not a metrics record of an iteration")
        except (OSError, ValueError) as exc:
            raise CheckpointError(
                f"--resume: {record} (the iteration being saved when the run stopped) is damaged "
                f"({_file_problem(record, exc)}); delete the folder {stage} and resume again"
            ) from exc
    if rec is not None and int(rec["iteration"]) == done - 1:
        for name in _STAGED_FILES:
            if (stage / name).exists():
                os.replace(stage / name, out / name)
        metrics = out / "metrics.jsonl"
        lines = metrics.read_text().splitlines() if metrics.is_file() else []
        kept = []
        for line in lines:  # earlier iterations' records (a torn or repeated line is dropped)
            try:
                if int(json.loads(line)["iteration"]) < int(rec["iteration"]):
                    kept.append(line + "\n")
            except (ValueError, KeyError, TypeError):
                continue
        _atomic_write_text(metrics, "".join(kept) + json.dumps(rec) + "\n")
    shutil.rmtree(stage)


def _worker_roll(args: tuple) -> Episode:
    maps, env_cfg, weights, tour, beta, seed, max_dec, tau = args
    torch.set_num_threads(1)
    net = load_policy_weights(weights)
    return roll_episode(maps, env_cfg, net, tour, beta, seed, max_dec, tau)


class Dataset:
    """Labelled compact clouds, kept as one concatenated points array with offsets."""

    def __init__(self) -> None:
        self.points: list[np.ndarray] = []
        self.n_frontier: list[int] = []
        self.labels: list[int] = []
        self.soft: list[tuple[np.ndarray, np.ndarray]] = []
        self.allowed: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.labels)

    def add(self, ep: Episode) -> None:
        self.points.extend(ep.points)
        self.n_frontier.extend(ep.n_frontier)
        self.labels.extend(ep.labels)
        self.soft.extend(ep.soft)
        self.allowed.extend(ep.allowed)

    def save(self, path: Path) -> None:
        lengths = np.array([len(p) for p in self.points], dtype=np.int64)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(
            tmp,
            points=np.concatenate(self.points) if self.points else np.zeros((0, 4), np.float32),
            lengths=lengths,
            n_frontier=np.array(self.n_frontier, dtype=np.int64),
            labels=np.array(self.labels, dtype=np.int64),
            soft_lengths=np.array([len(r) for r, _ in self.soft], dtype=np.int64),
            soft_rows=np.concatenate([r for r, _ in self.soft]) if self.soft else np.zeros(0, np.int64),
            soft_probs=np.concatenate([p for _, p in self.soft]) if self.soft else np.zeros(0),
            allowed=np.concatenate(self.allowed) if self.allowed else np.zeros(0, bool),
        )
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path) -> Dataset:
        ds = cls()
        with np.load(path, allow_pickle=False) as z:
            pts, lengths = z["points"], z["lengths"]
            ds.n_frontier = [int(v) for v in z["n_frontier"]]
            ds.labels = [int(v) for v in z["labels"]]
            if "soft_lengths" in z:
                so = np.concatenate([[0], np.cumsum(z["soft_lengths"])])
                rows, probs = z["soft_rows"], z["soft_probs"]
                ds.soft = [(rows[so[i] : so[i + 1]], probs[so[i] : so[i + 1]]) for i in range(len(so) - 1)]
            else:  # a dataset of hard labels only (written before soft labels existed)
                ds.soft = [(np.array([lab]), np.array([1.0])) for lab in ds.labels]
            nf_off = np.concatenate([[0], np.cumsum(ds.n_frontier)]).astype(np.int64)
            if "allowed" in z:
                allowed = np.asarray(z["allowed"], dtype=bool)
                ds.allowed = [allowed[nf_off[i] : nf_off[i + 1]] for i in range(len(ds.labels))]
            else:  # written before the dead-end mask existed: every row was choosable
                ds.allowed = [np.ones(n, dtype=bool) for n in ds.n_frontier]
        off = np.concatenate([[0], np.cumsum(lengths)])
        ds.points = [pts[off[i] : off[i + 1]] for i in range(len(lengths))]
        return ds


def load_init_dataset(path: Path, net: FrontierQNet) -> Dataset:
    """``ImitateConfig.init_dataset``, checked against the net's input channels."""
    if not path.is_file():
        raise ConfigError(f"init_dataset {path} does not exist")
    try:
        ds = Dataset.load(path)
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"init_dataset {path} is not an imitation dataset.npz ({exc})") from exc
    want = net.config.in_channels
    bad = {p.shape[1] for p in ds.points} - {want}
    if bad:
        raise ConfigError(
            f"init_dataset {path} holds clouds of {sorted(bad)} columns, the net reads {want} "
            "(NetConfig.group_feature must match the run that wrote it)"
        )
    return ds


def bc_loss(
    net: FrontierQNet,
    clouds: list[tuple[np.ndarray, int]],
    labels: list[tuple[np.ndarray, np.ndarray]] | np.ndarray,
    allowed: list[np.ndarray] | None = None,
) -> torch.Tensor:
    """Mean cross-entropy of the per-cloud softmax over frontier scores against the teacher's label:
    a row index (one-hot) or a (rows, probabilities) distribution per cloud. ``allowed`` (per cloud,
    ``bool [n_frontier]``, holding every labelled row) restricts each softmax to those rows."""
    batch = net.pack(clouds)
    q = net.forward_packed(batch)
    sizes = np.diff(batch.front_offsets).tolist()
    parts = list(torch.split(q, sizes))
    if allowed is not None:
        parts = [
            p.masked_fill(~torch.from_numpy(np.asarray(a, dtype=bool)), float("-inf"))
            for p, a in zip(parts, allowed, strict=True)
        ]
    losses = []
    for part, lab in zip(parts, labels, strict=True):
        if isinstance(lab, tuple):
            rows, prob = lab
            target = (part[torch.from_numpy(np.asarray(rows))] * torch.from_numpy(prob).to(part.dtype)).sum()
        else:
            target = part[int(lab)]
        losses.append(torch.logsumexp(part, 0) - target)
    return torch.stack(losses).mean()


def train_epochs(
    net: FrontierQNet, opt: torch.optim.Optimizer, ds: Dataset, cfg: ImitateConfig, rng: np.random.Generator
) -> float:
    net.train()
    losses = []
    n = len(ds)
    for _ in range(cfg.epochs):
        order = rng.permutation(n)
        for s in range(0, n, cfg.batch_size):
            idx = order[s : s + cfg.batch_size]
            clouds = [(ds.points[i], ds.n_frontier[i]) for i in idx]
            mask = [ds.allowed[i] for i in idx] if net.config.dead_ends else None
            loss = bc_loss(net, clouds, [ds.soft[i] for i in idx], mask)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses)) if losses else float("nan")


def imitate(
    out: str | Path,
    maps: list[str],
    init_weights: str | Path,
    config: ImitateConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    env_config: EnvConfig | None = None,
    log: Callable[[str], None] = print,
    iterations: int | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
) -> Path:
    """Run (or resume) DAgger into ``out``; returns the path of the trained ``dgcnn.safetensors``.

    ``iterations`` (with ``resume``) extends or shortens the recorded total: a finished run continues
    with iteration ``done``, beta following the same schedule; ``config.json`` records the new total.

    ``workers`` (default ``config.workers``) and ``ray_address`` choose where the episodes are rolled,
    not what they are (each episode has its own seed, and the results are gathered in order), so they
    may change on ``resume``: ``ray_address`` rolls them on that many Ray actors (the optional ``ray``
    extra; ``"local"``, ``"auto"``, ``"HOST:PORT"``, see :mod:`frontier4d.eval.ray_pool`). The parent
    loads the maps once and sends them, and sends each iteration's weights, so the other machines need
    frontier4d, not the map data. Training stays in this process."""
    if workers is not None:
        check_int("workers", workers, 1)
    from frontier4d.eval import ray_pool

    # on Ray, connected before anything is written (an unreachable cluster leaves no files); the CPUs
    # are those of a "local" instance
    with ray_pool.session(ray_address, workers or os.cpu_count() or 1):
        return _imitate(
            out,
            maps=maps,
            init_weights=init_weights,
            config=config,
            seed=seed,
            resume=resume,
            env_config=env_config,
            log=log,
            iterations=iterations,
            workers=workers,
            on_ray=ray_address is not None,
        )


def _imitate(
    out: str | Path,
    *,
    maps: list[str],
    init_weights: str | Path,
    config: ImitateConfig | None,
    seed: int,
    resume: bool,
    env_config: EnvConfig | None,
    log: Callable[[str], None],
    iterations: int | None,
    workers: int | None,
    on_ray: bool = False,
) -> Path:
    """:func:`imitate` (inside a Ray session when ``on_ray``)."""
    out = Path(out)
    cfg_path = out / "config.json"
    if iterations is not None and not resume:
        raise ConfigError("iterations= extends a resumed run; a new run takes config.iterations")
    if resume:
        if not cfg_path.is_file():
            raise CheckpointError(f"--resume: {out} holds no config.json of an imitation run")
        meta, config = _read_run_config(cfg_path)
        seed, maps = int(meta["seed"]), list(meta["maps"])
        if iterations is not None and int(iterations) != config.iterations:
            config = replace(config, iterations=int(iterations)).validate()
            meta["config"] = asdict(config)
            _atomic_write_text(cfg_path, json.dumps(meta, indent=2))
    else:
        config = (config or ImitateConfig()).validate()
        if cfg_path.exists():
            raise ConfigError(f"{out} already holds a run (config.json); pass --resume or another --out")
        if not maps:
            raise ConfigError("imitation needs at least one training map")
        net = _start_net(init_weights, config)  # a bad checkpoint fails before the folder exists
        if config.init_dataset:  # so does a bad init dataset
            init_ds = load_init_dataset(Path(config.init_dataset), net)
        from frontier4d.eval.records import output_folder

        output_folder(out, "imitation run folder")  # a path that cannot be a folder is one clear error
        _atomic_write_text(
            cfg_path,
            json.dumps(
                {
                    "kind": "imitate",
                    "config": asdict(config),
                    "seed": int(seed),
                    "maps": [str(m) for m in maps],
                    "init_weights": str(init_weights),
                    "git_revision": git_revision(),
                },
                indent=2,
            ),
        )
    if resume:  # an iteration killed while its files were put in place: finish (or drop) it
        _finish_commit(out)
    tour = TourConfig(**config.tour)
    env_config = env_config or replace(EnvConfig(), max_points=int(config.max_points))
    weights = out / "dgcnn.safetensors"
    done = iterations_done(out)
    if resume:
        if done:
            net = _resume_part(out, weights.name, lambda p: _start_net(p, config))
        else:
            net = _start_net(meta["init_weights"], config)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    ds = Dataset()
    if not done and config.init_dataset:
        ds = init_ds if not resume else load_init_dataset(Path(config.init_dataset), net)
    if done:
        ds = _resume_part(out, "dataset.npz", lambda p: _load_run_dataset(p, net))
        _resume_part(out, "optimizer.pt", lambda p: opt.load_state_dict(torch.load(p, weights_only=True)))
    else:
        save_policy_weights(net, out / "init.safetensors")
    n_workers = workers if workers is not None else config.workers
    pool = _ray_rollout_pool(maps, env_config, n_workers) if on_ray else None
    try:
        for it in range(done, config.iterations):
            t0 = time.perf_counter()
            beta = config.beta0 * config.beta_decay**it
            src = out / ("init.safetensors" if it == 0 else "dgcnn.safetensors")
            jobs = [
                (
                    maps,
                    env_config,
                    src,
                    tour,
                    beta,
                    episode_seed(seed, it, e),
                    config.max_decisions,
                    config.soft_tau_m,
                )
                for e in range(config.episodes_per_iter)
            ]
            if pool is not None:
                eps = _rollouts_on_ray(pool, jobs, src)
            elif n_workers > 1:
                import multiprocessing as mp

                with mp.get_context("spawn").Pool(n_workers) as mp_pool:
                    eps = mp_pool.map(_worker_roll, jobs, chunksize=1)
            else:
                eps = [roll_episode(maps, env_config, net, tour, beta, j[5], j[6], j[7]) for j in jobs]
            t_roll = time.perf_counter() - t0
            hits = [s == lab for ep in eps for s, lab in zip(ep.student, ep.labels, strict=True)]
            agree = float(np.mean(hits)) if hits else None
            for ep in eps:
                ds.add(ep)
            rng = np.random.default_rng(episode_seed(seed, it, 999))
            torch.manual_seed(episode_seed(seed, it, 998))
            loss = train_epochs(net, opt, ds, config, rng)
            rec = {
                "iteration": it,
                "beta": beta,
                "samples": len(ds),
                "new_samples": sum(len(e.labels) for e in eps),
                "agreement_before": agree,
                "loss": loss,
                "episode_path_at_goal_m": [e.path_at_goal_m for e in eps],
                "episode_explored": [e.explored for e in eps],
                "rollout_s": t_roll,
                "total_s": time.perf_counter() - t0,
            }
            _commit_iteration(out, net, opt, ds, rec)
            from frontier4d.viz.training import plot_imitation_curve

            plot_imitation_curve(out / "metrics.jsonl", out / "learning_curve.png")
            goal = [e.path_at_goal_m for e in eps if e.path_at_goal_m is not None]
            paths = f", mean path {np.mean(goal):.1f} m" if goal else ""
            log(
                f"iteration {it}: beta {beta:.3f}, {len(ds)} samples, agreement "
                f"{'-' if agree is None else f'{agree:.3f}'}, loss {loss:.4f}, {len(goal)}/{len(eps)} "
                f"episodes reached the goal{paths}, {rec['total_s']:.0f} s"
            )
    finally:
        if pool is not None:
            pool.close()
    return weights
