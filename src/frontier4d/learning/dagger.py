"""DAgger's configuration (:class:`ImitateConfig`) and data: episodes rolled with the teacher / student
mixture (in this process, worker processes or on Ray actors), the labelled dataset and the
behaviour-cloning loss and epochs
(the loop is :func:`frontier4d.learning.imitate.imitate`)."""

from __future__ import annotations

import copy
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d import interrupt
from frontier4d.config import EnvConfig, check_fields
from frontier4d.env import ExploreEnv, path_at_goal_or_none
from frontier4d.errors import ConfigError
from frontier4d.evaluation.ray_pool import ActorPool
from frontier4d.evaluation.seeding import derived_seed
from frontier4d.maps import OccupancyMap, load_map
from frontier4d.nets import FrontierQNet, obs_action
from frontier4d.nets.weights import load_policy_weights
from frontier4d.overrides import apply_value
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import (
    TourConfig,
    choose_tour_row,
    env_hidden_areas,
    tour_costs_and_choice,
    tour_first_costs,
)
from frontier4d.policies.dgcnn import (
    channel_tour_config,
    decision_inputs,
    masked_scores,
    state_decision_inputs,
)
from frontier4d.runs import atomic_savez, git_revision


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
    """The teacher's :class:`~frontier4d.planning.tours.TourConfig`. With ``hidden_min_cells > 0`` it is the
    privileged ``ptour`` teacher (it reads the true map; the student still sees only its observation),
    e.g. ``--set 'tour={"hidden_min_cells": 256}'``."""
    soft_tau_m: float = 0.0
    """0: the label is the teacher's choice (one-hot). > 0: a soft label over every stop the tour
    considers, ``p_i ~ exp(-(C_i - min C) / soft_tau_m)`` with ``C_i`` the length of the shortest open tour
    that visits stop ``i`` first (:func:`~frontier4d.planning.tours.tour_first_costs`): the teacher's ranking
    of all its candidates, not only its pick. The teacher then acts on ``argmin C``."""
    init_dataset: str = ""
    """Optional ``dataset.npz`` of an earlier run to start the aggregated dataset from (its clouds must
    have this net's input channels), e.g. to continue a run with another label rule."""
    group_feature: bool = False
    """Train a net with the group-size input channel (``NetConfig.group_feature``). Initial weights
    without it are widened by :func:`with_group_channel` (the new channel starts at weight 0, so the net
    starts out acting exactly as the initial weights do)."""
    tour_feature: bool = False
    """Train a net with the tour input channel (``NetConfig.tour_channel``: the ``dtour`` cost of
    visiting each point's group first). Initial weights without it are widened the same way, its
    channel at weight 0. With a privileged teacher (``hidden_min_cells``) the net learns where that
    teacher departs from the fair tour it is shown."""
    tour_prior: float = 0.0
    """When the tour channel is new to the initial weights: the starting value of its learned skip
    weight (``TourChannel.prior``); e.g. 8 starts the net out choosing the groups the fair tour
    chooses."""
    tour_commit_m: float = 0.0
    """> 0: the student's tour channel commits that many metres to the previous goal
    (the channel of the tour of that ``commit_m``, ``TourChannel.tour = "ctour"``; one value per row).
    Give the teacher the same ``tour.commit_m``, so that the channel is the teacher's own tour."""
    tour_split_m: float = 0.0
    """> 0: the student's tour channel cuts the frontier groups into pieces of at most that many metres
    (with ``tour_commit_m`` 1: the ``stour`` channel). Give the teacher the same ``tour.split_m``."""
    dead_ends: bool = False
    """Train a net that chooses only among the frontier rows the fair dead-end rules keep
    (``NetConfig.action_mask``, :func:`~frontier4d.planning.deadends.env_allowed_rows`): the student acts
    on the masked scores and the softmax of its loss runs over the kept rows only."""
    real_map: bool = False
    """Collect on :meth:`EnvConfig.real_map() <frontier4d.config.EnvConfig.real_map>`'s settings (the
    success, frontier and tracker rules for real SLAM maps) instead of ``EnvConfig()``'s; this config's
    ``max_points`` (and ``max_decisions`` per episode) still apply."""
    env: dict = field(default_factory=dict)
    """More ``EnvConfig`` settings of the collection episodes, applied last: dotted field names as
    ``frontier4d evaluate --env`` takes them, e.g. ``{"sensor_randomization": true,
    "sim.laser_noise_sigma_m": 0.03}`` (``frontier4d imitate --env FIELD=VALUE``)."""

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
        self.env_config()  # a bad env setting is named before any work
        return self

    def env_config(self) -> EnvConfig:
        """The ``EnvConfig`` of the collection episodes (``real_map``, ``max_points``, then ``env``)."""
        base = EnvConfig.real_map() if self.real_map else EnvConfig()
        cfg = replace(base, max_points=int(self.max_points))
        if not isinstance(self.env, dict):
            raise ConfigError(f"ImitateConfig.env must be a JSON object of EnvConfig fields: {self.env!r}")
        for name, value in self.env.items():
            where = f"ImitateConfig.env {name}={json.dumps(value)}"
            cfg = apply_value(cfg, str(name).split("."), value, where)
        return cfg


DAGGER_EPISODES, DAGGER_SHUFFLE, DAGGER_TORCH = 2, 3, 4
"""The streams of :func:`episode_seed`: the episodes, the dataset's shuffling, torch's generator."""


def episode_seed(seed: int, iteration: int, episode: int, stream: int = DAGGER_EPISODES) -> int:
    """Seed of episode ``episode`` of DAgger iteration ``iteration`` (its reset and its mixture coin):
    ``SeedSequence([seed, stream, iteration, episode])`` (any number of episodes per iteration)."""
    return derived_seed(seed, stream, iteration, episode)


def run_record(kind: str, config: Any, seed: int, maps: list, init_weights: Any) -> dict[str, Any]:
    """The ``config.json`` record of a DAgger run (single-robot or team): its kind, config, seed, maps,
    initial weights and the code's git revision."""
    return {
        "kind": kind,
        "config": asdict(config),
        "seed": int(seed),
        "maps": [str(m) for m in maps],
        "init_weights": str(init_weights),
        "git_revision": git_revision(),
    }


def iteration_line(
    it: int,
    beta: float,
    samples: int,
    agree: float | None,
    loss: float,
    goal: list,
    episodes: int,
    what: str,
    total_s: float,
) -> str:
    """The log line of one finished DAgger iteration; ``goal`` the path (or makespan, ``what``) of each
    episode that reached the goal."""
    mean = f", mean {what} {np.mean(goal):.1f} m" if goal else ""
    return (
        f"iteration {it}: beta {beta:.3f}, {samples} samples, agreement "
        f"{'-' if agree is None else f'{agree:.3f}'}, loss {loss:.4f}, {len(goal)}/{episodes} "
        f"episodes reached the goal{mean}, {total_s:.0f} s"
    )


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
    unless ``NetConfig.action_mask``)."""
    path_at_goal_m: float | None
    path_m: float
    explored: float
    decisions: int

    def add_state(
        self,
        cloud: Any,
        label: int,
        allowed: np.ndarray,
        student: int,
        soft: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Store one labelled state: ``cloud``'s points (a copy) and frontier count, the teacher's
        compact frontier row ``label`` (``soft``: its distribution; None: one-hot), the rows the student
        may choose and the student's choice."""
        self.points.append(cloud.points.copy())
        self.n_frontier.append(cloud.n_frontier)
        self.labels.append(label)
        self.soft.append(soft if soft is not None else (np.array([label]), np.array([1.0])))
        self.allowed.append(allowed)
        self.student.append(student)


def student_choice(net: FrontierQNet, cloud: Any, allowed: np.ndarray) -> int:
    """The compact frontier row of ``net``'s best score on ``cloud`` among the ``allowed`` rows
    (:func:`~frontier4d.policies.dgcnn.masked_scores`)."""
    with torch.no_grad():
        q = net.forward_packed(net.pack([cloud])).numpy()
    return int(np.argmax(masked_scores(q, allowed)))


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
        allowed = np.ones(cloud.n_frontier, dtype=bool)
        if rows_allowed is not None:
            allowed = rows_allowed[cloud.rows[: cloud.n_frontier]]
            allowed[label if soft is None else soft[0]] = True  # the teacher's points are always choosable
        s_act = student_choice(net, cloud, allowed)
        ep.add_state(cloud, label, allowed, s_act, soft)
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
    :func:`~frontier4d.planning.tours.tour_stops`."""
    reps, costs = tour_first_costs(state, tour, hidden, closed, prev_goal)
    logits = -(costs - costs.min()) / tau_m
    prob = np.exp(logits - logits.max())
    prob /= prob.sum()
    rows = np.array([teacher_label(cloud, int(r), obs_points) for r in reps], dtype=np.int64)
    uniq, inv = np.unique(rows, return_inverse=True)  # two stops in one voxel share their mass
    return int(reps[int(np.argmin(costs))]), (uniq, np.bincount(inv, weights=prob))


def ray_rollout_pool(maps: list, env_config: EnvConfig, n_actors: int) -> Any:
    """Ray actors that roll DAgger episodes, each holding the training maps, loaded here once (the env
    would load the same specs the same way, so the episodes are those of a local run)."""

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
        return worker_roll((list(maps), job[1], path, *job[3:]))  # the local worker's job, here


def rollouts_on_ray(pool: Any, jobs: list[tuple], src: Path) -> list[Episode]:
    """The jobs' episodes, in job order, rolled on ``pool`` with the weights in ``src``."""
    weights = (src.read_bytes(), src.with_suffix(".json").read_text())
    eps: list[Any] = [None] * len(jobs)
    for i, ep in pool.stream(_ray_roll, [(None, *j[1:]) for j in jobs], extra=(weights,)):
        eps[i] = copy.deepcopy(ep)  # own, writable arrays, not read-only views of Ray's object store
    return eps


def worker_roll(args: tuple) -> Episode:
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
        atomic_savez(
            path,
            points=np.concatenate(self.points) if self.points else np.zeros((0, 4), np.float32),
            lengths=lengths,
            n_frontier=np.array(self.n_frontier, dtype=np.int64),
            labels=np.array(self.labels, dtype=np.int64),
            soft_lengths=np.array([len(r) for r, _ in self.soft], dtype=np.int64),
            soft_rows=np.concatenate([r for r, _ in self.soft]) if self.soft else np.zeros(0, np.int64),
            soft_probs=np.concatenate([p for _, p in self.soft]) if self.soft else np.zeros(0),
            allowed=np.concatenate(self.allowed) if self.allowed else np.zeros(0, bool),
        )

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
            mask = [ds.allowed[i] for i in idx] if net.config.masks_dead_ends else None
            loss = bc_loss(net, clouds, [ds.soft[i] for i in idx], mask)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    net.eval()
    return float(np.mean(losses)) if losses else float("nan")
