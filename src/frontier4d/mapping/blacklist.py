"""Frontier cells the path tracker failed to reach (explore_lite-style blacklist, with retries).

After a decision ends ``"stuck"`` or ``"unreachable"``, :meth:`FrontierBlacklist.add` records an *entry*
for its goal cell. While an entry is active, the frontier cells it covers are no frontier for
:func:`frontier4d.mapping.build_state` (its ``excluded_frontier``: they join the obstacle set, ``b = 0``),
so no policy picks them again at once. Two scopes (``EnvConfig.blacklist_radius_m``):

* a radius in metres: the entry covers the cells whose centres lie within that distance of the goal
  cell's centre (explore_lite blacklists goals and skips frontiers within a few cells of one);
* ``None``: the entry covers the goal's whole 8-connected frontier group as it was at the failure (the
  rule before the radius existed; one failed decision can remove the whole frontier of an open area).

Retry (``EnvConfig.blacklist_retry``): an entry watches the square window of half-size
``EnvConfig.blacklist_watch_m`` around its goal and is dropped, so its cells are frontiers again, as soon
as the number of *known* cells in that window has changed since the failure: the map near the goal has
changed, so the tracker may get there now. Known cells never become unknown again, so the count only
grows and every entry is retried at most as often as new cells near it are discovered (laser noise that
flips a cell between FREE and OCCUPIED does not count as a change).

A block never shuts the robot in: when the state built with the blocked cells has no frontier left,
the environment lifts every block (:meth:`FrontierBlacklist.clear_blocks`, the entries' cells stay
blacklisted) and builds it again, so the stuck passage is tried once more rather than the episode
ending with reachable frontiers on the map (two stuck decisions at the two ways out of a pocket among
furniture used to end it).

An episode whose every remaining frontier cell is covered by an active entry has no reachable frontier
on its current map: each of them was the target (or a neighbour of the target) of a failed decision, and
nothing near it has been seen since.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from frontier4d.errors import ConfigError
from frontier4d.grid import UNKNOWN


@dataclass(frozen=True)
class _Entry:
    cells: np.ndarray  # int64 [K, 2] the blacklisted frontier cells (padded grid)
    blocked: np.ndarray  # int64 [B, 2] cells no path may cross (where the robot got stuck)
    window: tuple[int, int, int, int]  # (r0, r1, c0, c1) half-open watch window
    known: int  # known cells in the window at the failure


class FrontierBlacklist:
    """The blacklisted frontier cells of one episode (module docstring).

    Args:
        shape: ``(H, W)`` of the belief grid.
        resolution_m: metres per cell.
        radius_m: an entry covers the cells within this distance of its goal; ``None`` = the goal's group.
        watch_m: half-size (metres) of the window whose newly known cells retry an entry.
        retry: whether entries are retried when their window changes (False: blacklisted for good).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        resolution_m: float,
        radius_m: float | None = 0.3,
        watch_m: float = 1.0,
        retry: bool = True,
    ) -> None:
        if radius_m is not None and not (radius_m >= 0 and math.isfinite(radius_m)):
            raise ConfigError(
                f"blacklist radius must be a finite number of metres >= 0 or None, got {radius_m!r}"
            )
        if not (watch_m >= 0 and math.isfinite(watch_m)):
            raise ConfigError(
                f"blacklist watch window must be a finite number of metres >= 0, got {watch_m!r}"
            )
        self.shape = (int(shape[0]), int(shape[1]))
        self.resolution_m = float(resolution_m)
        self.radius_m = radius_m
        self.watch_cells = int(math.ceil(watch_m / self.resolution_m))
        self.retry = bool(retry)
        self._entries: list[_Entry] = []
        self._mask = np.zeros(self.shape, dtype=bool)
        self._blocked = np.zeros(self.shape, dtype=bool)
        self._count = 0
        self._n_blocked = 0

    @property
    def n_cells(self) -> int:
        """Cells covered by the active entries."""
        return self._count

    @property
    def blocked(self) -> np.ndarray | None:
        """``bool [H, W]`` the cells no path may cross (``build_state``'s ``blocked``), or None."""
        return self._blocked if self._n_blocked else None

    @property
    def n_entries(self) -> int:
        return len(self._entries)

    @property
    def mask(self) -> np.ndarray | None:
        """``bool [H, W]`` the covered cells, or None when nothing is blacklisted (for ``build_state``)."""
        return self._mask if self._count else None

    def _window(self, rc: tuple[int, int], half: int) -> tuple[int, int, int, int]:
        h, w = self.shape
        r, c = rc
        return max(r - half, 0), min(r + half + 1, h), max(c - half, 0), min(c + half + 1, w)

    @staticmethod
    def _known(belief: np.ndarray, window: tuple[int, int, int, int]) -> int:
        r0, r1, c0, c1 = window
        return int(np.count_nonzero(belief[r0:r1, c0:c1] != UNKNOWN))

    def _disc(self, centre: tuple[int, int], radius_cells: float) -> np.ndarray:
        r0, r1, c0, c1 = self._window(centre, int(math.floor(radius_cells)))
        rr, cc = np.mgrid[r0:r1, c0:c1]
        keep = (rr - centre[0]) ** 2 + (cc - centre[1]) ** 2 <= radius_cells * radius_cells + 1e-9
        return np.stack([rr[keep], cc[keep]], axis=1).astype(np.int64)

    def add(
        self,
        goal_rc: tuple[int, int],
        belief: np.ndarray,
        group_cells: np.ndarray | None = None,
        stuck_at: tuple[tuple[int, int], float, tuple[int, int]] | None = None,
    ) -> None:
        """Blacklist the failed goal ``goal_rc`` (padded grid) on the current ``belief``;
        ``group_cells`` (``int [K, 2]``) are its frontier group's cells, needed when ``radius_m`` is None.

        ``stuck_at = (cell, radius_cells, robot_cell)``: the point of the path the robot could not get
        past; the cells within ``radius_cells`` of it, except those within that radius of the robot's
        cell, become blocked for paths until the entry is retried (so the next plan goes another way)."""
        goal = (int(goal_rc[0]), int(goal_rc[1]))
        if self.radius_m is None:
            if group_cells is None:
                raise ConfigError("a group blacklist (radius None) needs the goal's frontier group cells")
            cells = np.concatenate([np.asarray(group_cells, dtype=np.int64).reshape(-1, 2), [goal]])
        else:
            cells = self._disc(goal, self.radius_m / self.resolution_m)
        blocked = np.zeros((0, 2), dtype=np.int64)
        window = self._window(goal, self.watch_cells)
        if stuck_at is not None:
            (br, bc), rad, (rr, rc) = stuck_at
            blocked = self._disc((int(br), int(bc)), float(rad))
            near = (blocked[:, 0] - rr) ** 2 + (blocked[:, 1] - rc) ** 2 <= rad * rad + 1e-9
            blocked = blocked[~near]
            # the entry is retried when the map changes near the goal or near the blocked passage
            bw = self._window((int(br), int(bc)), self.watch_cells)
            window = (
                min(window[0], bw[0]),
                max(window[1], bw[1]),
                min(window[2], bw[2]),
                max(window[3], bw[3]),
            )
        self._entries.append(_Entry(cells, blocked, window, self._known(belief, window)))
        self._rebuild()

    def _rebuild(self) -> None:
        self._mask[...] = False
        self._blocked[...] = False
        for e in self._entries:
            self._mask[e.cells[:, 0], e.cells[:, 1]] = True
            self._blocked[e.blocked[:, 0], e.blocked[:, 1]] = True
        self._count = int(self._mask.sum())
        self._n_blocked = int(self._blocked.sum())

    def clear_blocks(self) -> bool:
        """Lift every entry's blocked cells (their frontier cells stay blacklisted); True if any were."""
        if not self._n_blocked:
            return False
        empty = np.zeros((0, 2), dtype=np.int64)
        self._entries = [_Entry(e.cells, empty, e.window, e.known) for e in self._entries]
        self._rebuild()
        return True

    def refresh(self, belief: np.ndarray) -> bool:
        """Drop the entries whose watch window gained known cells (when ``retry``); True if any was."""
        if not (self.retry and self._entries):
            return False
        keep = [e for e in self._entries if self._known(belief, e.window) == e.known]
        if len(keep) == len(self._entries):
            return False
        self._entries = keep
        self._rebuild()
        return True
