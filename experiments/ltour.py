"""``ltour``: the tour with a *learned* dead-end filter (what ``ptour`` knows, guessed from the map).

**An experiment that lost** (issue 5, session 6; ``docs/results.md``): on the validation maps every
filter setting made the tour longer, so no filter weights are shipped and ``reproduce`` skips the
policy. It stays as the tested pipeline for the next attempt.

``ptour`` (:mod:`frontier4d.planning.tours`) skips the frontier groups that hide less than ``1 m^2`` of unseen
free space, which it reads off the true map. Teaching the Q-network its choices directly failed (issue 5,
DAgger run 6): the student, unable to see why a group was skipped, learned to skip near groups blindly.
Here the question is asked separately, where the answer can be graded:

* **The net.** A :class:`~frontier4d.nets.FrontierQNet` (same DGCNN, same input as the ``dgcnn`` policy)
  whose per-frontier-point output is the logit of "this point's group hides at least ``hidden_min_cells``
  unseen free cells" (:func:`~frontier4d.planning.tours.group_hidden_areas`). A group's probability is the
  mean of its points'.
* **Data** (:func:`collect_episode`). Episodes on train maps driven by the (non-privileged) discount-0.5
  tour. At every decision the compact cloud is stored with each frontier point's label, computed from the
  true map; points of groups the tour drops by size carry no label.
* **Loss** (:func:`filter_loss`). Binary cross-entropy, each labelled group weighing as much as any
  other within its cloud; ``--area-weight`` weighs an open group by its hidden area (the episodes
  store it) so that calling a large room closed costs more than calling a sliver open.
* **The policy.** The discount-0.5 tour over the groups whose predicted probability is at least
  ``threshold`` (``near_m``: only groups within that path distance may be closed), with the tour's
  fallbacks when that leaves none; or, with ``penalty_m``, the tour over every group with that many
  metres added to the first-stop cost of a closed one. It reads only the belief map and the observation,
  like ``tour``: a fair baseline, not a privileged one.

Commands (``python -m experiments.ltour --help``)::

    python -m experiments.ltour collect --maps-file MAPS.txt --out DATA --episodes 400
    python -m experiments.ltour train --data DATA --out RUN --epochs 3 --stride 3
    frontier4d evaluate --policies ltour --checkpoint RUN/ltour.safetensors --option ltour.threshold=0.2 ...

``collect`` writes one ``ep<seed>.npz`` per episode and skips the ones present (it resumes);
``train`` starts from the shipped ``dgcnn`` weights and writes ``RUN/ltour.safetensors`` after each epoch.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.nets import FrontierQNet
from frontier4d.nets.weights import WEIGHTS_DIR, load_policy_weights, resolve_weights
from frontier4d.planning.deadends import group_cell_counts
from frontier4d.planning.tours import TourConfig, choose_tour_row, env_hidden_areas, tour_first_costs
from frontier4d.policies.classic import frontier_rows
from frontier4d.policies.registry import register_policy

SHIPPED_FILTER = WEIGHTS_DIR / "ltour.safetensors"
LTOUR_TOUR = TourConfig(discount=0.5)
"""The tour ``ltour`` plans with: the discount-0.5 tour (the best fair teacher on the validation maps)."""


def point_groups(state: Any, cloud: Any) -> np.ndarray:
    """Frontier group of each compact frontier point of ``cloud`` (``int64 [cloud.n_frontier]``)."""
    rows = np.asarray(cloud.rows[: cloud.n_frontier])
    return np.asarray(state.frontier_group_of_point)[rows].astype(np.int64)


def group_probabilities(logits: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """Mean sigmoid of the points of each group (``float64 [n_groups]``); a group without points gets 1
    (nothing is known against it, so it is kept)."""
    p = 1.0 / (1.0 + np.exp(-np.asarray(logits, dtype=np.float64)))
    s = np.bincount(groups, weights=p, minlength=n_groups)
    c = np.bincount(groups, minlength=n_groups)
    return np.where(c > 0, s / np.maximum(c, 1), 1.0)


def filter_cloud(net: FrontierQNet, obs: dict, env: Any) -> Any:
    """The compact cloud ``net`` reads at this decision, with the channels its config takes from the
    bound environment (the tour channel of the shipped ``dgcnn`` weights, which ``train`` starts from)."""
    from frontier4d.policies.dgcnn import cloud_and_mask

    return cloud_and_mask(net, obs, env, net.config, mask=False)[0]


@dataclass
class FilterEpisode:
    points: list[np.ndarray]
    n_frontier: list[int]
    labels: list[np.ndarray]
    """Per state, float32 [n_frontier]: 1 where the point's group hides enough free space."""
    groups: list[np.ndarray]
    """Per state, int64 [n_frontier]: each point's group (for the per-group loss weights), -1 for the
    points of groups smaller than the tour's ``min_cells`` (the tour drops those anyway: no loss)."""
    areas: list[np.ndarray] = dataclasses.field(default_factory=list)
    """Per state, int64 [n_frontier]: the unseen free cells behind each point's group (the label before
    its threshold; empty for episodes written before it was stored)."""


def collect_episode(
    maps: list[str],
    env_config: Any,
    net: FrontierQNet,
    hidden_min_cells: int,
    seed: int,
    max_decisions: int,
    tour: TourConfig = LTOUR_TOUR,
    env: Any = None,
) -> FilterEpisode:
    """One episode driven by the tour ``tour``; every decision's cloud as ``net`` reads it, labelled.
    ``env``: an environment to use instead of a new ``ExploreEnv(maps, env_config)``."""
    if env is None:
        from frontier4d.env import ExploreEnv

        env = ExploreEnv(maps=maps, config=env_config)
    obs, _ = env.reset(seed=seed)
    ep = FilterEpisode([], [], [], [])
    for _ in range(max_decisions):
        state = env.unwrapped.state
        if state.n_frontier == 0:
            break
        cloud = filter_cloud(net, obs, env)
        groups = point_groups(state, cloud)
        hidden = env_hidden_areas(env)
        sizes = group_cell_counts(state)
        ep.points.append(cloud.points.copy())
        ep.n_frontier.append(cloud.n_frontier)
        ep.labels.append((hidden[groups] >= hidden_min_cells).astype(np.float32))
        ep.groups.append(np.where(sizes[groups] >= tour.min_cells, groups, -1))
        ep.areas.append(hidden[groups].astype(np.int64))
        obs, _, term, trunc, _ = env.step(choose_tour_row(state, tour))
        if term or trunc:
            break
    return ep


def filter_loss(net: FrontierQNet, clouds, labels, groups, areas=None) -> torch.Tensor:
    """Binary cross-entropy of the per-point logits, each group of a cloud weighing as much as any other
    and each cloud as much as any other; points of group -1 carry no loss. With ``areas`` (per cloud, the
    hidden cells behind each point's group), an open group weighs ``1 + log2(1 + area / 256)`` instead
    of 1: calling a large room closed is the costly mistake."""
    q = net.forward_packed(net.pack(clouds))
    y = torch.from_numpy(np.concatenate(labels))
    w = []
    for g in groups:
        g = np.asarray(g)
        _, inv, cnt = np.unique(g, return_inverse=True, return_counts=True)
        n_groups = int(np.unique(g[g >= 0]).size)
        w.append(np.where(g >= 0, 1.0 / (cnt[inv] * max(n_groups, 1)), 0.0))
    if areas is not None:
        w = [
            wi * np.where(lab > 0, 1.0 + np.log2(1.0 + np.asarray(a, dtype=np.float64) / 256.0), 1.0)
            for wi, a, lab in zip(w, areas, labels, strict=True)
        ]
    wt = torch.from_numpy(np.concatenate(w)).to(q.dtype)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(q, y, reduction="none")
    return (bce * wt).sum() / len(clouds)


class LearnedTourPolicy:
    """The tour over the frontier groups the filter net believes open (see the module docstring)."""

    name = "ltour"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        threshold: float = 0.5,
        discount: float | None = None,
        near_m: float | None = None,
        penalty_m: float | None = None,
    ) -> None:
        if not 0.0 <= float(threshold) <= 1.0:
            raise ConfigError(f"ltour threshold must be in [0, 1], got {threshold}")
        self.threshold = float(threshold)
        self.near_m = np.inf if near_m is None else float(near_m)
        self.penalty_m = None if penalty_m is None else float(penalty_m)
        if checkpoint is None and not SHIPPED_FILTER.is_file():
            raise CheckpointError(
                f"no ltour filter weights are shipped ({SHIPPED_FILTER} does not exist); pass a trained "
                "filter as checkpoint=RUN/ltour.safetensors (--checkpoint on the command line)"
            )
        self.checkpoint = resolve_weights(checkpoint, SHIPPED_FILTER, "ltour.safetensors", "ltour")
        self.net = load_policy_weights(self.checkpoint)
        cfg = LTOUR_TOUR if discount is None else dataclasses.replace(LTOUR_TOUR, discount=float(discount))
        self.tour = cfg.validate()
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env

    def open_groups(self, obs: dict, state: Any) -> np.ndarray:
        """``bool [n_frontier_groups]``: the groups the filter keeps."""
        cloud = filter_cloud(self.net, obs, self._env)
        with torch.no_grad():
            logits = self.net.forward_packed(self.net.pack([cloud])).numpy()
        n_groups = int(state.n_frontier_groups)
        prob = group_probabilities(logits, point_groups(state, cloud), n_groups)
        # the filter is trained on the groups the tour keeps by size; a smaller one is never "open", so
        # when every kept group looks closed the tour falls back to all of them, not to the slivers
        big = group_cell_counts(state) >= self.tour.min_cells
        nf = state.n_frontier
        near = np.full(n_groups, np.inf)
        np.minimum.at(near, state.frontier_group_of_point[:nf], state.points[:nf, 3])
        return ((prob >= self.threshold) | (near > self.near_m)) & big

    def act(self, obs: dict[str, np.ndarray]) -> int:
        if self._env is None:
            raise ConfigError("the ltour policy needs reset(env) before act(): it reads the walkable map")
        frontier_rows(obs)
        state = self._env.unwrapped.state
        open_ = self.open_groups(obs, state)
        if self.penalty_m is None:
            return choose_tour_row(state, self.tour, closed=~open_)
        reps, costs = tour_first_costs(state, self.tour)
        closed = ~open_[state.frontier_group_of_point[reps]]
        return int(reps[int(np.argmin(costs + self.penalty_m * closed))])


@register_policy("ltour")
def make_ltour(
    checkpoint: str | None = None,
    threshold: float = 0.5,
    discount: float | None = None,
    near_m: float | None = None,
    penalty_m: float | None = None,
) -> LearnedTourPolicy:
    return LearnedTourPolicy(
        checkpoint=checkpoint, threshold=threshold, discount=discount, near_m=near_m, penalty_m=penalty_m
    )


# --------------------------------------------------------------------------------------------- pipeline
COLLECT_SEED0 = 7_000_000
"""Episode ``i`` of ``collect`` resets with seed ``COLLECT_SEED0 + i``."""


def save_episode(ep: FilterEpisode, path: Path) -> None:
    """One episode as ``.npz`` (written to a temporary name, then renamed: a killed run leaves no half)."""
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(
        tmp,
        points=np.concatenate(ep.points) if ep.points else np.zeros((0, 5), np.float32),
        lengths=np.array([len(p) for p in ep.points], dtype=np.int64),
        n_frontier=np.array(ep.n_frontier, dtype=np.int64),
        labels=np.concatenate(ep.labels) if ep.labels else np.zeros(0, np.float32),
        groups=np.concatenate(ep.groups) if ep.groups else np.zeros(0, np.int64),
        areas=np.concatenate(ep.areas) if ep.areas else np.zeros(0, np.int64),
    )
    tmp.replace(path)


def load_episodes(folder: Path, stride: int = 1) -> tuple[FilterEpisode, np.ndarray]:
    """Every ``ep*.npz`` of ``folder`` as one :class:`FilterEpisode` (every ``stride``-th state of each
    episode), and the episode index of each state."""
    files = sorted(f for f in Path(folder).glob("ep*.npz") if not f.name.endswith(".tmp.npz"))
    if not files:
        raise ConfigError(f"{folder} holds no ep*.npz episodes (run `collect` first)")
    out = FilterEpisode([], [], [], [])
    episode = []
    for k, f in enumerate(files):
        try:
            with np.load(f, allow_pickle=False) as z:
                arr = {name: z[name] for name in ("points", "lengths", "n_frontier", "labels", "groups")}
                areas = z["areas"] if "areas" in z.files else None
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"{f} is not an ltour episode file ({exc})") from exc
        off = np.concatenate([[0], np.cumsum(arr["lengths"])])
        foff = np.concatenate([[0], np.cumsum(arr["n_frontier"])])
        for i in range(0, len(arr["lengths"]), stride):
            out.points.append(arr["points"][off[i] : off[i + 1]])
            out.n_frontier.append(int(arr["n_frontier"][i]))
            out.labels.append(arr["labels"][foff[i] : foff[i + 1]])
            out.groups.append(arr["groups"][foff[i] : foff[i + 1]])
            if areas is not None and len(areas) == len(arr["labels"]):
                out.areas.append(areas[foff[i] : foff[i + 1]])
            episode.append(k)
    return out, np.array(episode, dtype=np.int64)


def group_scores(net: FrontierQNet, data: FilterEpisode, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(predicted open probability, true label) of every labelled group of the states ``idx``."""
    probs, truth = [], []
    net.eval()
    with torch.no_grad():
        for s in range(0, len(idx), 64):
            part = idx[s : s + 64]
            q = net.forward_packed(net.pack([(data.points[i], data.n_frontier[i]) for i in part])).numpy()
            o = 0
            for i in part:
                qi, g, y = q[o : o + data.n_frontier[i]], data.groups[i], data.labels[i]
                o += data.n_frontier[i]
                m = g >= 0
                if m.any():
                    u, inv = np.unique(g[m], return_inverse=True)
                    probs.append(group_probabilities(qi[m], inv, len(u)))
                    t = np.zeros(len(u))
                    t[inv] = y[m]
                    truth.append(t)
    if not probs:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(probs), np.concatenate(truth)


def train_filter(
    net: FrontierQNet,
    data: FilterEpisode,
    train_idx: np.ndarray,
    epochs: int,
    rng: np.random.Generator,
    lr: float = 3e-4,
    batch_size: int = 32,
    after_epoch: Any = None,
    area_weight: bool = False,
) -> list[float]:
    """Adam on :func:`filter_loss`, ``epochs`` passes over the states ``train_idx`` (``area_weight``: the
    loss weighted by the hidden areas); ``after_epoch(e, mean_loss)`` is called after each. Returns the
    mean loss of each epoch."""
    if area_weight and len(data.areas) != len(data.points):
        raise ConfigError("area_weight needs episodes that stored the hidden areas (collect them again)")
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    means = []
    for e in range(epochs):
        net.train()
        order = rng.permutation(train_idx)
        losses = []
        for s in range(0, len(order), batch_size):
            b = order[s : s + batch_size]
            loss = filter_loss(
                net,
                [(data.points[i], data.n_frontier[i]) for i in b],
                [data.labels[i] for i in b],
                [data.groups[i] for i in b],
                [data.areas[i] for i in b] if area_weight else None,
            )
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        net.eval()
        means.append(float(np.mean(losses)) if losses else float("nan"))
        if after_epoch is not None:
            after_epoch(e, means[-1])
    return means


def _collect_job(args: tuple) -> tuple[int, FilterEpisode]:
    maps, env_config, seed, max_decisions = args
    torch.set_num_threads(1)
    from frontier4d.policies.dgcnn import SHIPPED_WEIGHTS

    net = load_policy_weights(SHIPPED_WEIGHTS)
    return seed, collect_episode(maps, env_config, net, 256, seed, max_decisions)


def _cli_collect(a: Any) -> None:
    from multiprocessing import get_context

    from frontier4d.config import EnvConfig

    maps = Path(a.maps_file).read_text().split() if Path(a.maps_file).is_file() else []
    if not maps:
        raise ConfigError(f"--maps-file {a.maps_file} is missing or lists no map")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    env_config = dataclasses.replace(EnvConfig(), max_points=32768)
    seeds = [s for s in range(COLLECT_SEED0, COLLECT_SEED0 + a.episodes) if not (out / f"ep{s}.npz").exists()]
    jobs = [(maps, env_config, s, a.max_decisions) for s in seeds]
    with get_context("spawn").Pool(a.workers) as pool:
        for seed, ep in pool.imap_unordered(_collect_job, jobs):
            save_episode(ep, out / f"ep{seed}.npz")
            print(f"ltour collect: episode {seed}: {len(ep.points)} states", flush=True)


def _cli_train(a: Any) -> None:
    from frontier4d.nets.weights import save_policy_weights
    from frontier4d.policies.dgcnn import SHIPPED_WEIGHTS

    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    data, episode = load_episodes(Path(a.data), a.stride)
    val_ep = rng.random(int(episode.max()) + 1) < 0.1  # a tenth of the episodes, never trained on
    tr, va = np.flatnonzero(~val_ep[episode]), np.flatnonzero(val_ep[episode])
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    net = load_policy_weights(SHIPPED_WEIGHTS)
    print(f"ltour train: {len(data.points)} states, {len(tr)} train, {len(va)} validation", flush=True)

    def report(e: int, loss: float) -> None:
        save_policy_weights(net, out / "ltour.safetensors")
        p, y = group_scores(net, data, va)
        msg = f"ltour train: epoch {e} loss {loss:.4f}; validation groups {len(y)}, closed {1 - y.mean():.3f}"
        for thr in (0.05, 0.2, 0.5):
            shut = p < thr
            prec = float((y[shut] == 0).mean()) if shut.any() else float("nan")
            rec = float(shut[y == 0].mean())
            msg += f"; p<{thr}: closes {shut.mean():.3f}, precision {prec:.3f}, recall {rec:.3f}"
        print(msg, flush=True)

    train_filter(net, data, tr, a.epochs, rng, after_epoch=report, area_weight=a.area_weight)


def main(argv: list[str] | None = None) -> int:
    import argparse

    from frontier4d.errors import Frontier4DError

    ap = argparse.ArgumentParser(prog="python -m experiments.ltour", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="labelled states from tour episodes on train maps")
    c.add_argument("--maps-file", required=True, help="a text file of map specs (train maps only)")
    c.add_argument("--out", required=True)
    c.add_argument("--episodes", type=int, default=400)
    c.add_argument("--max-decisions", type=int, default=600)
    c.add_argument("--workers", type=int, default=2)
    t = sub.add_parser("train", help="train the filter net on collected states")
    t.add_argument("--data", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--epochs", type=int, default=3)
    t.add_argument("--stride", type=int, default=3, help="keep every N-th state of an episode")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--area-weight", action="store_true", help="weigh open groups by their hidden area")
    a = ap.parse_args(argv)
    for name in ("episodes", "max_decisions", "workers", "epochs", "stride"):
        if getattr(a, name, 1) < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    try:
        (_cli_collect if a.cmd == "collect" else _cli_train)(a)
    except Frontier4DError as exc:
        import sys

        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
