"""Experience replay of compact, variable-size clouds (paper Sec. IV-D: "the tuple (X_t, f_t, X_t+1, r_t+1)
is saved in a replay buffer").

Each transition stores only the valid rows of the state and of the next state (``[n, 4]`` float32 or
float16) plus their frontier counts, never the padded ``N_max`` arrays. ``discount`` is ``gamma**n`` of
the n-step return the reward sums (``gamma`` for one-step transitions). A sampled batch is padded to its
own largest cloud by :func:`frontier4d.nets.collate`. :class:`ReplayBuffer` is the simple buffer of the
padded nets (weight / cnn learners); :class:`StateReplay` is the dgcnn learner's: every state stored once,
with its stored spatial kNN graph, sampled for packed batches (:func:`frontier4d.nets.pack`). Both, and the
cnn learner's crop buffer, keep their per-transition columns in a :class:`TransitionRing`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frontier4d.errors import CheckpointError, ConfigError


@dataclass
class Sample:
    """A sampled minibatch (numpy; the learner collates and moves it to its device)."""

    obs: list[tuple[np.ndarray, int]]
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: list[tuple[np.ndarray, int]]
    terminated: np.ndarray
    discounts: np.ndarray


def _check_capacity_dtype(capacity: int, dtype: str) -> None:
    if capacity < 1:
        raise ConfigError(f"replay capacity must be >= 1, got {capacity}")
    if dtype not in ("float32", "float16"):
        raise ConfigError(f"replay dtype must be float32 or float16, got {dtype!r}")


def _check_frontier_action(action: int, n_frontier: int) -> None:
    if not 0 <= action < n_frontier:
        raise ConfigError(f"replay: action {action} outside the {n_frontier} frontier rows")


class TransitionRing:
    """The per-transition columns every replay buffer keeps in a ring of ``capacity`` slots: action,
    (n-step) return, terminated flag and bootstrap discount, plus the write slot ``pos`` and fill ``size``.

    A buffer stores its states (its own layout) at slot ``self.pos`` and then calls :meth:`_push`;
    ``sample`` draws slots with :meth:`_draw` and reads the columns with :meth:`_columns`; ``save`` writes
    :meth:`_ring_arrays` next to its states and ``load`` rebuilds the states in ``_from_npz`` (the ring
    columns and the error handling are :meth:`load`'s).
    """

    label = "replay"
    """How the buffer's error messages name it."""

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self._actions = np.zeros(self.capacity, dtype=np.int64)
        self._rewards = np.zeros(self.capacity, dtype=np.float32)
        self._terminated = np.zeros(self.capacity, dtype=bool)
        self._discounts = np.zeros(self.capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def _push(self, action: int, reward: float, terminated: bool, discount: float) -> None:
        """Write the columns of the transition whose states are at slot ``pos``; advance the ring."""
        i = self.pos
        self._actions[i], self._rewards[i] = action, reward
        self._terminated[i], self._discounts[i] = terminated, discount
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def _draw(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """``batch_size`` slots drawn uniformly with replacement from the filled part."""
        if self.size == 0:
            raise ConfigError(f"{self.label}: cannot sample from an empty buffer")
        return rng.integers(0, self.size, size=batch_size)

    def _columns(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "actions": self._actions[idx].copy(),
            "rewards": self._rewards[idx].copy(),
            "terminated": self._terminated[idx].copy(),
            "discounts": self._discounts[idx].copy(),
        }

    def _ring_arrays(self) -> dict[str, np.ndarray]:
        n = self.size
        return {
            "pos": np.int64(self.pos),
            "size": np.int64(n),
            "actions": self._actions[:n],
            "rewards": self._rewards[:n],
            "terminated": self._terminated[:n],
            "discounts": self._discounts[:n],
        }

    @classmethod
    def _from_npz(cls, z) -> TransitionRing:
        """A buffer with the states of an opened ``.npz`` (the ring columns are filled by :meth:`load`)."""
        raise NotImplementedError

    @classmethod
    def load(cls, path: str | Path) -> TransitionRing:
        """Read a buffer of this class written by its ``save``; any problem is a :class:`CheckpointError`."""
        try:
            with np.load(path, allow_pickle=False) as z:
                buf = cls._from_npz(z)
                n = int(z["size"])
                buf._actions[:n], buf._rewards[:n] = z["actions"], z["rewards"]
                buf._terminated[:n], buf._discounts[:n] = z["terminated"], z["discounts"]
                buf.size, buf.pos = n, int(z["pos"])
        except (OSError, KeyError, ValueError) as exc:
            raise CheckpointError(f"cannot read {cls.label} buffer {path}: {exc}") from exc
        return buf


class ReplayBuffer(TransitionRing):
    """A ring buffer of ``capacity`` transitions (paper Table 1: 50,000)."""

    def __init__(self, capacity: int, dtype: str = "float32") -> None:
        _check_capacity_dtype(capacity, dtype)
        super().__init__(capacity)
        self.dtype = np.dtype(dtype)
        self._obs: list[np.ndarray | None] = [None] * self.capacity
        self._next: list[np.ndarray | None] = [None] * self.capacity
        self._obs_nf = np.zeros(self.capacity, dtype=np.int64)
        self._next_nf = np.zeros(self.capacity, dtype=np.int64)

    def add(
        self,
        obs: np.ndarray,
        obs_nf: int,
        action: int,
        reward: float,
        next_obs: np.ndarray,
        next_nf: int,
        terminated: bool,
        discount: float,
    ) -> None:
        _check_frontier_action(action, obs_nf)
        i = self.pos
        self._obs[i] = np.ascontiguousarray(obs, dtype=self.dtype)
        self._next[i] = np.ascontiguousarray(next_obs, dtype=self.dtype)
        self._obs_nf[i], self._next_nf[i] = obs_nf, next_nf
        self._push(action, reward, terminated, discount)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Sample:
        idx = self._draw(batch_size, rng)
        return Sample(
            obs=[(self._obs[i].astype(np.float32), int(self._obs_nf[i])) for i in idx],
            next_obs=[(self._next[i].astype(np.float32), int(self._next_nf[i])) for i in idx],
            **self._columns(idx),
        )

    def mean_points(self) -> float:
        if self.size == 0:
            return 0.0
        return float(np.mean([self._obs[i].shape[0] for i in range(self.size)]))

    # ---- persistence (npz, no pickle) ----
    def save(self, path: str | Path) -> None:
        """Write the buffer to ``path`` (an ``.npz``; the caller makes the write atomic)."""
        n = self.size
        obs = [self._obs[i] for i in range(n)]
        nxt = [self._next[i] for i in range(n)]
        empty = np.zeros((0, 4), dtype=self.dtype)
        np.savez(
            path,
            capacity=np.int64(self.capacity),
            dtype=np.array(self.dtype.name),
            obs_points=np.concatenate(obs) if n else empty,
            obs_len=np.array([o.shape[0] for o in obs], dtype=np.int64),
            next_points=np.concatenate(nxt) if n else empty,
            next_len=np.array([o.shape[0] for o in nxt], dtype=np.int64),
            obs_nf=self._obs_nf[:n],
            next_nf=self._next_nf[:n],
            **self._ring_arrays(),
        )

    @classmethod
    def _from_npz(cls, z) -> ReplayBuffer:
        buf = cls(int(z["capacity"]), str(z["dtype"]))
        n = int(z["size"])
        o_split = np.cumsum(z["obs_len"])[:-1]
        n_split = np.cumsum(z["next_len"])[:-1]
        obs = np.split(z["obs_points"], o_split) if n else []
        nxt = np.split(z["next_points"], n_split) if n else []
        for i in range(n):
            buf._obs[i], buf._next[i] = obs[i], nxt[i]
        buf._obs_nf[:n], buf._next_nf[:n] = z["obs_nf"], z["next_nf"]
        return buf


@dataclass
class StateSample:
    """A sampled minibatch of :class:`StateReplay`: clouds as ``(points float32, n_frontier, graph)``."""

    obs: list[tuple[np.ndarray, int, np.ndarray | None]]
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: list[tuple[np.ndarray, int, np.ndarray | None]]
    terminated: np.ndarray
    discounts: np.ndarray
    demo: np.ndarray
    """True for demonstration transitions (the large-margin loss applies to them)."""
    next_allowed: list[np.ndarray | None] | None = None
    """Per transition, the next state's ``CompactCloud.allowed`` (None: every frontier row)."""

    @staticmethod
    def concat(parts: list[StateSample]) -> StateSample:
        masks = None
        if any(p.next_allowed is not None for p in parts):
            masks = [m for p in parts for m in (p.next_allowed or [None] * len(p.actions))]
        return StateSample(
            obs=[o for p in parts for o in p.obs],
            actions=np.concatenate([p.actions for p in parts]),
            rewards=np.concatenate([p.rewards for p in parts]),
            next_obs=[o for p in parts for o in p.next_obs],
            terminated=np.concatenate([p.terminated for p in parts]),
            discounts=np.concatenate([p.discounts for p in parts]),
            demo=np.concatenate([p.demo for p in parts]),
            next_allowed=masks,
        )


class StateReplay(TransitionRing):
    """Replay of compact clouds where every *state* is stored once, with its spatial kNN graph.

    The state a transition arrives in is the state the next transition leaves from, so storing
    ``(X_t, X_t+1)`` per transition (what :class:`ReplayBuffer` does) keeps every cloud twice. Here states
    live in a table with reference counts and transitions hold two state ids: half the memory, and the
    ``int16/int32 [n, k]`` graph computed when the state was observed (``CompactCloud.graph``) is kept with
    it, so no update ever recomputes a kNN. Sharing is found by identity among the most recently added
    clouds (the learner passes the same ``CompactCloud`` object as ``next_state`` of one transition and
    ``state`` of a later one; n-step transitions are at most ``n`` pushes apart).

    ``demo=True`` marks every transition of this buffer as a demonstration (DQfD's permanent demo set).
    Memory, default net (k = 20): ~16 B/point of float32 points + 40 B/point of int16 graph; 50,000 states
    of 600 points ~ 1.7 GB (``store_graphs=False``: 0.5 GB, graphs recomputed at sampling, ~1 ms a cloud).
    """

    check_actions = True
    """Whether an action must be a frontier row of its state (False: an action set of its own)."""

    def __init__(
        self,
        capacity: int,
        dtype: str = "float32",
        *,
        store_graphs: bool = True,
        demo: bool = False,
        share_window: int = 16,
    ) -> None:
        _check_capacity_dtype(capacity, dtype)
        super().__init__(capacity)
        self.dtype = np.dtype(dtype)
        self.store_graphs = bool(store_graphs)
        self.demo = bool(demo)
        self.share_window = int(share_window)
        self._states: dict[int, tuple[np.ndarray, int, np.ndarray | None]] = {}
        self._allowed: dict[int, np.ndarray] = {}  # the states that carry a dead-end mask
        self._refs: dict[int, int] = {}
        self._next_sid = 0
        self._recent: deque = deque()  # (cloud object, sid), newest last
        self._obs_sid = np.full(self.capacity, -1, dtype=np.int64)
        self._next_sid_of = np.full(self.capacity, -1, dtype=np.int64)

    @property
    def n_states(self) -> int:
        return len(self._states)

    def _new_state(
        self, points: np.ndarray, nf: int, graph: np.ndarray | None, allowed: np.ndarray | None = None
    ) -> int:
        sid = self._next_sid
        self._next_sid += 1
        p = np.ascontiguousarray(points, dtype=self.dtype)
        g = None
        if self.store_graphs and graph is not None:
            g = np.ascontiguousarray(graph, dtype=np.int16 if len(p) < 2**15 else np.int32)
        self._states[sid] = (p, int(nf), g)
        if allowed is not None:
            a = np.asarray(allowed, dtype=bool)
            if a.shape != (int(nf),):
                raise ConfigError(f"replay: allowed has shape {a.shape}, expected ({int(nf)},)")
            self._allowed[sid] = a.copy()
        self._refs[sid] = 0
        return sid

    def _sid(self, cloud) -> int:
        for obj, sid in self._recent:
            if obj is cloud and sid in self._states:
                return sid
        if isinstance(cloud, tuple):
            sid = self._new_state(cloud[0], cloud[1], cloud[2] if len(cloud) > 2 else None)
        else:
            sid = self._new_state(
                cloud.points, cloud.n_frontier, cloud.graph, getattr(cloud, "allowed", None)
            )
        self._recent.append((cloud, sid))
        while len(self._recent) > self.share_window:
            self._recent.popleft()
        return sid

    def _release(self, sid: int) -> None:
        self._refs[sid] -= 1
        if self._refs[sid] <= 0:
            del self._refs[sid]
            del self._states[sid]
            self._allowed.pop(sid, None)

    def add(self, state, action: int, reward: float, next_state, terminated: bool, discount: float) -> None:
        """Store ``(X, f, G, X')``; ``state`` / ``next_state`` are ``CompactCloud`` or
        ``(points, n_frontier[, graph])``."""
        if self.check_actions:
            nf = state.n_frontier if not isinstance(state, tuple) else int(state[1])
            _check_frontier_action(action, nf)
        s, s2 = self._sid(state), self._sid(next_state)
        i = self.pos
        if self.size == self.capacity:  # overwrite the oldest transition
            self._release(int(self._obs_sid[i]))
            self._release(int(self._next_sid_of[i]))
        self._refs[s] += 1
        self._refs[s2] += 1
        self._obs_sid[i], self._next_sid_of[i] = s, s2
        self._push(action, reward, terminated, discount)

    def _cloud(self, sid: int) -> tuple[np.ndarray, int, np.ndarray | None]:
        p, nf, g = self._states[int(sid)]
        return (p if p.dtype == np.float32 else p.astype(np.float32)), nf, g

    def take(self, idx: np.ndarray) -> StateSample:
        """The transitions at ring positions ``idx``."""
        masks = [self._allowed.get(int(self._next_sid_of[i])) for i in idx] if self._allowed else None
        return StateSample(
            obs=[self._cloud(self._obs_sid[i]) for i in idx],
            next_obs=[self._cloud(self._next_sid_of[i]) for i in idx],
            demo=np.full(len(idx), self.demo),
            next_allowed=masks,
            **self._columns(idx),
        )

    def sample(self, batch_size: int, rng: np.random.Generator) -> StateSample:
        return self.take(self._draw(batch_size, rng))

    def mean_points(self) -> float:
        if not self._states:
            return 0.0
        return float(np.mean([s[0].shape[0] for s in self._states.values()]))

    # ---- persistence (npz, no pickle) ----
    def save(self, path: str | Path) -> None:
        """Write the buffer to ``path`` (an ``.npz``; the caller makes the write atomic). States are
        written in id order with their graphs, so a resumed run samples exactly the same batches."""
        sids = sorted(self._states)
        where = {s: j for j, s in enumerate(sids)}
        pts = [self._states[s][0] for s in sids]
        graphs = [self._states[s][2] for s in sids]
        has_g = np.array([g is not None for g in graphs], dtype=bool)
        n = self.size
        gdtype = np.int16 if all(len(p) < 2**15 for p in pts) else np.int32
        remap = np.vectorize(lambda s: where[int(s)], otypes=[np.int64])
        np.savez(
            path,
            kind=np.array("state-replay-v1"),
            capacity=np.int64(self.capacity),
            dtype=np.array(self.dtype.name),
            store_graphs=np.bool_(self.store_graphs),
            demo=np.bool_(self.demo),
            share_window=np.int64(self.share_window),
            points=np.concatenate(pts) if pts else np.zeros((0, 4), self.dtype),
            lengths=np.array([len(p) for p in pts], dtype=np.int64),
            n_frontier=np.array([self._states[s][1] for s in sids], dtype=np.int64),
            has_graph=has_g,
            graphs=(
                np.concatenate([g.astype(gdtype) for g in graphs if g is not None])
                if has_g.any()
                else np.zeros((0, 1), np.int32)
            ),
            has_allowed=np.array([s in self._allowed for s in sids], dtype=bool),
            allowed=(
                np.concatenate([self._allowed[s] for s in sids if s in self._allowed])
                if self._allowed
                else np.zeros(0, bool)
            ),
            obs_state=remap(self._obs_sid[:n]) if n else np.zeros(0, np.int64),
            next_state=remap(self._next_sid_of[:n]) if n else np.zeros(0, np.int64),
            **self._ring_arrays(),
        )

    @classmethod
    def _from_npz(cls, z) -> StateReplay:
        if str(z["kind"]) != "state-replay-v1":
            raise ValueError(f"unknown replay kind {z['kind']}")
        buf = cls(
            int(z["capacity"]),
            str(z["dtype"]),
            store_graphs=bool(z["store_graphs"]),
            demo=bool(z["demo"]),
            share_window=int(z["share_window"]),
        )
        lengths = z["lengths"]
        pts = np.split(z["points"], np.cumsum(lengths)[:-1]) if len(lengths) else []
        has_g = z["has_graph"]
        g_len = lengths[has_g]
        gs = iter(np.split(z["graphs"], np.cumsum(g_len)[:-1]) if len(g_len) else [])
        nfs = z["n_frontier"]
        # written before the dead-end mask existed: no state carries one
        has_a = z["has_allowed"] if "has_allowed" in z else np.zeros(len(pts), dtype=bool)
        a_len = nfs[has_a]
        masks = iter(np.split(z["allowed"], np.cumsum(a_len)[:-1]) if len(a_len) else [])
        for j, p in enumerate(pts):
            g = next(gs) if has_g[j] else None
            buf._new_state(p, int(nfs[j]), g, next(masks) if has_a[j] else None)
        n = int(z["size"])
        buf._obs_sid[:n], buf._next_sid_of[:n] = z["obs_state"], z["next_state"]
        for s in np.concatenate([z["obs_state"], z["next_state"]]):
            buf._refs[int(s)] += 1
        return buf
