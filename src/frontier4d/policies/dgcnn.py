"""The learned ``dgcnn`` policy: argmax of the DGCNN frontier Q-network over the frontier rows.

``make_policy("dgcnn")`` loads the shipped weights ``frontier4d/weights/dgcnn.safetensors`` (+ the
``dgcnn.json`` sidecar naming its :class:`~frontier4d.nets.NetConfig`); ``checkpoint=`` may name another
``.safetensors`` file (with its sidecar), a training run folder (its final ``dgcnn.safetensors``, else its
latest checkpoint) or a checkpoint folder. The observation is voxel-down-sampled exactly as in training
(``NetConfig.voxel_size_m``, with the same spatial kNN graph) and the chosen compact frontier index is
mapped back to its observation row.

Weights trained with ``NetConfig.action_mask = "dead_ends"`` (the shipped ones are) choose only among the
frontier rows the fair dead-end rules keep (:func:`frontier4d.planning.deadends.env_allowed_rows`). That
reads the belief map of the environment bound by ``reset(env)``, like the ``tour`` and ``cost``
policies; ``dead_ends=False`` scores every frontier row from the observation alone. Weights with a
``NetConfig.tour_channel`` also read the tour channel (the cost of visiting each stop first in the tour
of the planner it names, :data:`CHANNEL_TOURS`) off the same environment (:func:`decision_inputs`: one
pass of the dead-end rules serves both).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.errors import ActionError, CheckpointError, ConfigError
from frontier4d.nets import obs_action
from frontier4d.nets.weights import WEIGHTS_DIR, load_policy_weights, resolve_device, resolve_weights
from frontier4d.planning.deadends import (
    DEFAULT_RULES,
    MASK_MIN_CELLS,
    allowed_frontier_rows,
    dead_end_groups,
)
from frontier4d.planning.tours import tour_cost_rows
from frontier4d.policies.registry import register_policy
from frontier4d.policies.tour import CTOUR_CONFIG, DTOUR_CONFIG, STOUR_CONFIG

SHIPPED_WEIGHTS = WEIGHTS_DIR / "dgcnn.safetensors"

CHANNEL_TOURS: dict[str, Any] = {"dtour": DTOUR_CONFIG, "ctour": CTOUR_CONFIG, "stour": STOUR_CONFIG}
"""The tour planners a net's :class:`~frontier4d.nets.netconfig.TourChannel` may name, with their
:class:`~frontier4d.planning.tours.TourConfig`: the channel holds that tour's
:func:`~frontier4d.planning.tours.tour_cost_rows`."""


def resolve_checkpoint(checkpoint: str | Path | None) -> Path:
    """The ``.safetensors`` file a checkpoint argument names (see the module docstring)."""
    if checkpoint is None and not SHIPPED_WEIGHTS.is_file():
        raise CheckpointError(
            f"no trained dgcnn weights are shipped ({SHIPPED_WEIGHTS} does not exist); train one with "
            "`frontier4d train --out RUN` and pass checkpoint=RUN/dgcnn.safetensors "
            "(--checkpoint on the command line)"
        )
    return resolve_weights(checkpoint, SHIPPED_WEIGHTS, "dgcnn.safetensors", "dgcnn")


class DGCNNPolicy:
    """Greedy policy of a trained frontier Q-network (paper: ``f* = argmax_f Q(X_t, f)``)."""

    name = "dgcnn"

    def __init__(
        self, checkpoint: str | Path | None = None, device: str = "cpu", dead_ends: bool | None = None
    ) -> None:
        self.device = resolve_device(device)
        self.checkpoint = resolve_checkpoint(checkpoint)
        self.net = load_policy_weights(self.checkpoint, self.device)
        self.config = self.net.config
        if dead_ends is not None and not isinstance(dead_ends, bool):
            raise ConfigError(f"dgcnn dead_ends must be true or false, got {dead_ends!r}")
        self.dead_ends = bool(self.config.masks_dead_ends if dead_ends is None else dead_ends)
        if self.config.tour_feature:
            try:
                channel_tour_config(self.config)
            except ConfigError as exc:
                raise CheckpointError(f"checkpoint {self.checkpoint}: {exc}") from None
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        """Bind the environment (read for the dead-end mask and the tour channel); the policy itself is
        deterministic."""
        self._env = env

    def _bound_env(self) -> Any:
        if self._env is None:
            reads = [
                what
                for what, on in (
                    (
                        "the dead-end mask (NetConfig.action_mask; dead_ends=False turns it off)",
                        self.dead_ends,
                    ),
                    ("the tour channel (NetConfig.tour_channel)", self.config.tour_feature),
                )
                if on
            ]
            raise ConfigError(
                f"this dgcnn policy reads {' and '.join(reads)} from the environment: call reset(env) "
                "before act()"
            )
        return self._env

    def cloud(self, obs: dict) -> tuple[Any, np.ndarray | None]:
        """(the compact cloud the net scores, the dead-end mask on its frontier rows or None)."""
        if not (self.dead_ends or self.config.tour_feature):
            return self.net.cloud_from_obs(obs), None
        return cloud_and_mask(self.net, obs, self._bound_env(), self.config, self.dead_ends)

    @torch.no_grad()
    def scores(self, cloud: Any) -> np.ndarray:
        """The net's Q-value of every frontier row of ``cloud``."""
        return self.net.forward_packed(self.net.pack([cloud], self.device)).cpu().numpy()

    def allowed_rows(self, obs: dict) -> np.ndarray | None:
        """``bool`` per observation row: the rows :meth:`act` may choose, the frontier rows of the compact
        cloud (voxel representatives, the rows :meth:`q_values` scores) that the dead-end mask keeps;
        None without the mask."""
        if not self.dead_ends:
            return None
        cloud, allowed = self.cloud(obs)
        out = np.zeros(len(np.asarray(obs["valid_mask"])), dtype=bool)
        rows = cloud.rows[: cloud.n_frontier]
        out[rows] = allowed if allowed is not None and allowed.any() else True  # none kept: no mask
        return out

    def q_values(self, obs: dict) -> np.ndarray:
        """Q-value of every observation row (``-inf`` for non-frontier rows and voxel-dropped rows; not
        masked by the dead-end rules)."""
        cloud, _ = self.cloud(obs)
        out = np.full(len(np.asarray(obs["valid_mask"])), -np.inf, dtype=np.float32)
        if cloud.n_frontier == 0:
            return out
        out[cloud.rows[: cloud.n_frontier]] = self.scores(cloud)
        return out

    def act(self, obs: dict) -> int:
        if not np.asarray(obs["frontier_mask"]).any():
            raise ActionError(f"{self.name}: the observation has no frontier point to choose")
        cloud, allowed = self.cloud(obs)
        q = self.scores(cloud)
        if allowed is not None:
            q = masked_scores(q, allowed)
        return obs_action(cloud, int(np.argmax(q)))


def decision_inputs(
    env: Any, config: Any, mask: bool | None = None
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """What a net of ``config`` (:class:`~frontier4d.nets.NetConfig`) reads from the bound environment
    besides the observation, from one pass of the fair dead-end rules over its belief:

    * ``allowed``, ``bool [n_frontier]``: the frontier rows the rules keep
      (:func:`~frontier4d.planning.deadends.frontier_mask`), when ``mask`` (default
      ``config.masks_dead_ends``), else None;
    * ``tour_cost``, ``float32 [n_frontier]``: :func:`~frontier4d.planning.tours.tour_cost_rows` of the
      channel's tour (:func:`channel_tour_config`), the observation's ``tour_cost`` for a net with a
      ``config.tour_channel``, else None.

    Frontier rows come first in the observation, so both index observation rows too."""
    u = env.unwrapped
    prev_goal = u.last_goal_rc if reads_last_goal(config) else None
    return state_decision_inputs(u.sim.belief, u.state, config, mask, prev_goal=prev_goal)


def cloud_and_mask(
    net: Any, obs: dict, env: Any, config: Any, mask: bool | None = None
) -> tuple[Any, np.ndarray | None]:
    """(``net``'s compact cloud of ``obs`` with the tour channel a ``config`` net reads off ``env``, the
    dead-end mask of :func:`decision_inputs` on the cloud's frontier rows or None): what the ``dgcnn``
    policy and the DQN learner act on."""
    allowed, tour_cost = decision_inputs(env, config, mask)
    if tour_cost is not None:
        obs = {**obs, "tour_cost": tour_cost}
    cloud = net.cloud_from_obs(obs)
    return cloud, None if allowed is None else allowed[cloud.rows[: cloud.n_frontier]]


def state_decision_inputs(
    belief: np.ndarray,
    state: Any,
    config: Any,
    mask: bool | None = None,
    closed: np.ndarray | None = None,
    tour_cost: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """:func:`decision_inputs` of a :class:`~frontier4d.mapping.FrontierState` built from ``belief``.

    ``closed`` (:func:`~frontier4d.planning.deadends.dead_end_groups` of the default rules) and
    ``tour_cost`` (the channel tour's :func:`~frontier4d.planning.tours.tour_cost_rows`), when a caller
    has them already for this state (a teacher running that tour), are used instead of being computed
    again. ``prev_goal``: the previous decision's goal cell, read when :func:`reads_last_goal`."""

    mask = config.masks_dead_ends if mask is None else mask
    if not (mask or config.tour_feature):
        return None, None
    if closed is None:
        closed = dead_end_groups(belief, state, DEFAULT_RULES)
    allowed = allowed_frontier_rows(closed, state, MASK_MIN_CELLS) if mask else None
    if not config.tour_feature:
        tour_cost = None
    elif tour_cost is None:
        tour_cost = tour_cost_rows(state, channel_tour_config(config), closed, prev_goal)
    return allowed, tour_cost


def channel_tour_config(config: Any) -> Any:
    """The :class:`~frontier4d.planning.tours.TourConfig` whose
    :func:`~frontier4d.planning.tours.tour_cost_rows` a net of ``config`` reads as its tour channel: that
    of the planner its ``tour_channel.tour`` names (:data:`CHANNEL_TOURS`); ``dtour``'s for a net without
    a channel. An unknown name is a ConfigError."""
    channel = getattr(config, "tour_channel", None)
    name = "dtour" if channel is None else channel.tour
    if name not in CHANNEL_TOURS:
        raise ConfigError(
            f"the tour channel names the tour {name!r}, which is none of {', '.join(CHANNEL_TOURS)}"
        )
    return CHANNEL_TOURS[name]


def reads_last_goal(config: Any) -> bool:
    """True when a net of ``config`` reads the previous decision's goal (its channel's tour commits to it:
    ``TourConfig.commit_m > 0``)."""
    return bool(getattr(config, "tour_feature", False)) and channel_tour_config(config).commit_m > 0.0


def channel_tour_name(commit_m: float, split_m: float) -> str:
    """The name in :data:`CHANNEL_TOURS` of the tour with this commitment and split (metres); any other
    pair is a ConfigError."""
    for name, cfg in CHANNEL_TOURS.items():
        if (cfg.commit_m, cfg.split_m) == (float(commit_m), float(split_m)):
            return name
    known = "; ".join(f"{n}: {c.commit_m!r}, {c.split_m!r}" for n, c in CHANNEL_TOURS.items())
    raise ConfigError(
        f"no tour of a tour channel commits {commit_m!r} m and splits at {split_m!r} m (the tours with "
        f"their commit_m, split_m: {known})"
    )


def masked_scores(q: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """``q`` with the entries not ``allowed`` set to ``-inf`` (``q`` itself when none is allowed: a
    voxel can merge the kept rows into a dropped representative)."""
    if not allowed.any():
        return q
    return np.where(allowed, q, -np.inf).astype(q.dtype)


@register_policy("dgcnn")
def make_dgcnn(
    checkpoint: str | None = None, device: str = "cpu", dead_ends: bool | None = None
) -> DGCNNPolicy:
    return DGCNNPolicy(checkpoint=checkpoint, device=device, dead_ends=dead_ends)
