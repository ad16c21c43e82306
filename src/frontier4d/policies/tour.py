"""The tour policies: ``tour`` (the shortest open tour over the frontier groups, first stop chosen),
``ptour`` (privileged teacher), ``dtour`` (dead-end rules, discount 0.5), ``ctour`` (commits 1 m to the last
goal) and ``stour`` (groups split into 2 m pieces); the solver is :mod:`frontier4d.planning.tours`."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from frontier4d.errors import ConfigError
from frontier4d.planning.deadends import (
    DEFAULT_RULES,
    dead_end_groups,
)
from frontier4d.planning.tours import TourConfig, choose_tour_row, env_hidden_areas
from frontier4d.policies.classic import frontier_rows
from frontier4d.policies.registry import register_policy

PTOUR_CONFIG = TourConfig(hidden_min_cells=256)
"""The ``ptour`` teacher: the tour over the groups with at least 1 m^2 (256 cells at 16 px/m) of unseen
free space behind them."""


@register_policy("tour")
class TourPolicy:
    """Follow the first leg of the shortest open tour through the nearest frontier groups (see module)."""

    name = "tour"
    default_config = TourConfig()

    def __init__(
        self,
        k: int | None = None,
        min_cells: int | None = None,
        discount: float | None = None,
        hidden_min_cells: int | None = None,
        pocket_min_cells: int | None = None,
        pocket_erode_cells: int | None = None,
        sparse_max_cells: int | None = None,
        sparse_frac: float | None = None,
        sparse_radius_cells: int | None = None,
        commit_m: float | None = None,
        commit_radius_m: float | None = None,
        split_m: float | None = None,
        config: TourConfig | None = None,
    ):
        given = {
            "k": k,
            "min_cells": min_cells,
            "discount": discount,
            "hidden_min_cells": hidden_min_cells,
            "pocket_min_cells": pocket_min_cells,
            "pocket_erode_cells": pocket_erode_cells,
            "sparse_max_cells": sparse_max_cells,
            "sparse_frac": sparse_frac,
            "sparse_radius_cells": sparse_radius_cells,
            "commit_m": commit_m,
            "commit_radius_m": commit_radius_m,
            "split_m": split_m,
        }
        # values as given: TourConfig.validate checks their types (True or 1.5 is not a k)
        cfg = dataclasses.replace(
            config or self.default_config, **{n: v for n, v in given.items() if v is not None}
        )
        self.config = cfg.validate()
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env

    def act(self, obs: dict[str, np.ndarray]) -> int:
        if self._env is None:
            raise ConfigError(
                f"the {self.name} policy needs reset(env) before act(): it reads the walkable map"
            )
        frontier_rows(obs)  # a clear error when there is nothing to choose
        hidden = env_hidden_areas(self._env) if self.config.privileged else None
        u = self._env.unwrapped
        cfg = self.config
        closed = dead_end_groups(u.sim.belief, u.state, cfg) if cfg.filters_dead_ends else None
        prev_goal = u.last_goal_rc if cfg.commit_m > 0.0 else None
        return choose_tour_row(u.state, cfg, hidden, closed, prev_goal)


@register_policy("ptour")
class PrivilegedTourPolicy(TourPolicy):
    """The tour that knows which frontier groups hide no free space (privileged: reads the true map)."""

    name = "ptour"
    default_config = PTOUR_CONFIG


DTOUR_CONFIG = TourConfig(discount=0.5, **dataclasses.asdict(DEFAULT_RULES))
"""The ``dtour`` policy: the discount-0.5 tour that skips the groups the fair dead-end rules close."""


@register_policy("dtour")
class DeadEndTourPolicy(TourPolicy):
    """The tour over the frontier groups that the belief-only dead-end rules keep (fair: no true map)."""

    name = "dtour"
    default_config = DTOUR_CONFIG


CTOUR_CONFIG = dataclasses.replace(DTOUR_CONFIG, commit_m=1.0)
"""The ``ctour`` policy: ``dtour`` committed by 1 m to the previous decision's goal (``commit_m``)."""


@register_policy("ctour")
class CommittedTourPolicy(TourPolicy):
    """``dtour`` that keeps heading for where it was driving: the frontier rows closer than 0.5 m to the
    previous goal count 1 m nearer (``TourConfig.commit_m``; fair: the robot's own memory)."""

    name = "ctour"
    default_config = CTOUR_CONFIG


STOUR_CONFIG = dataclasses.replace(CTOUR_CONFIG, split_m=2.0)
"""The ``stour`` policy: ``ctour`` whose stops are pieces of at most 2 m of the frontier groups."""


@register_policy("stour")
class SplitTourPolicy(TourPolicy):
    """``ctour`` over pieces of the frontier groups (``TourConfig.split_m``: long frontiers are cut into
    pieces of at most 2 m, each a stop of the tour; fair: the belief only)."""

    name = "stour"
    default_config = STOUR_CONFIG
