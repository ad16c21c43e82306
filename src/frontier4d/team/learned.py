"""The learned team policy ``team_dgcnn`` (issue 29, build item 4): the DGCNN frontier Q-network reading the
deciding robot's cloud with its teammates in it.

The cloud is the one the single-robot ``dgcnn`` policy builds (:func:`~frontier4d.policies.dgcnn.
cloud_and_mask`'s inputs: the deciding robot's compact, voxel-down-sampled cloud of its planning map with
the group channel, the ``stour`` tour channel and the dead-end mask of its own belief), plus one point
per ``team_points`` row of the observation (:class:`~frontier4d.team.env.TeamExploreEnv`): every
teammate's position (point type 2 in the third channel, where a frontier point has 1 and an obstacle 0)
and its current goal (type 3), at their start-frame (x, y). Team points are neither frontier rows nor
voxel-down-sampled, their group and tour channels are 0 (as an obstacle point's), and they join the
spatial kNN graph and the global max-pool like any point, so the same net reads a team of any size; a
team of one adds no point, and the policy then acts exactly as ``dgcnn`` with the same weights.

The fourth channel ``d`` of a team point is its straight-line distance from the deciding robot, raised to
the cloud's least ``d`` when it is smaller: the net anchors its coordinates at the point of least ``d``
(:func:`~frontier4d.nets.qnet.normalise_packed`), and that anchor stays the contour point nearest the
robot, as for one robot.

Weights: ``checkpoint=`` as for ``dgcnn`` (a ``.safetensors`` file with its sidecar, a training run
folder such as ``python -m frontier4d.learning.team_imitate``'s, or a checkpoint folder); without one,
the shipped single-robot weights (``frontier4d/weights/dgcnn.safetensors``), which have never seen a
team point.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from frontier4d.errors import ConfigError
from frontier4d.nets.cloud import CompactCloud, compact_from_obs
from frontier4d.nets.knn import spatial_knn
from frontier4d.policies.dgcnn import DGCNNPolicy, decision_inputs

TEAM_POINT_ROW = -1
"""The observation row a team point's entry in ``CompactCloud.rows`` holds (it is no observation row)."""


def team_points_of(obs: dict) -> np.ndarray:
    """``float32 [M, 4]``: the observation's ``team_points`` rows in use (``team_mask``), in their order;
    no row for an observation without ``team_points`` (a single-robot environment's)."""
    if "team_points" not in obs:
        return np.zeros((0, 4), dtype=np.float32)
    if "team_mask" not in obs:
        raise ConfigError("the observation has team_points but no team_mask (a TeamExploreEnv has both)")
    rows = np.asarray(obs["team_points"], dtype=np.float32)
    mask = np.asarray(obs["team_mask"]).astype(bool)
    if rows.ndim != 2 or rows.shape[1] != 4 or mask.shape != rows.shape[:1]:
        raise ConfigError(
            f"team_points must be [R, 4] with a team_mask of R entries, got {rows.shape} and {mask.shape}"
        )
    return rows[mask]


def with_team_points(cloud: CompactCloud, team: np.ndarray, k: int | None) -> CompactCloud:
    """``cloud`` (built without its graph) with the ``team`` rows (:func:`team_points_of`) appended as
    points after its obstacle rows (0 in the channels after the fourth), ``d`` raised to the cloud's least
    ``d``, and the spatial ``k``-NN graph of all its points (None: none)."""
    pts = cloud.points
    if len(team):
        extra = np.zeros((len(team), pts.shape[1]), dtype=np.float32)
        extra[:, :4] = team
        if len(pts):
            extra[:, 3] = np.maximum(extra[:, 3], pts[:, 3].min())
        pts = np.concatenate([pts, extra])
    rows = np.concatenate([cloud.rows, np.full(len(team), TEAM_POINT_ROW, dtype=np.int64)])
    graph = spatial_knn(pts[:, :2], k) if k is not None else None
    return CompactCloud(points=pts, n_frontier=cloud.n_frontier, rows=rows, graph=graph)


def team_cloud(
    net: Any, obs: dict, tour_cost: np.ndarray | None = None, allowed: np.ndarray | None = None
) -> tuple[CompactCloud, np.ndarray | None]:
    """(the compact cloud ``net`` reads: the observation's cloud with the tour channel ``tour_cost``
    (per observation frontier row, when the net reads one) and its team points; ``allowed`` (the dead-end
    mask per observation frontier row, or None) on the cloud's frontier rows)."""
    cfg = net.config
    if tour_cost is not None:
        obs = {**obs, "tour_cost": tour_cost}
    base = compact_from_obs(
        obs,
        cfg.voxel_size_m,
        k=None,
        group_feature=getattr(cfg, "group_feature", False),
        tour_feature=getattr(cfg, "tour_feature", False),
    )
    cloud = with_team_points(base, team_points_of(obs), net.graph_k)
    return cloud, None if allowed is None else allowed[cloud.rows[: cloud.n_frontier]]


class TeamDGCNNPolicy(DGCNNPolicy):
    """``argmax_f Q(X_t, f)`` over the deciding robot's frontier rows, ``X_t`` its cloud with its
    teammates' positions and goals as points of types 2 and 3 (module docstring). The weights, the
    device, the dead-end mask, the scores and the choice are the ``dgcnn`` policy's
    (:class:`~frontier4d.policies.dgcnn.DGCNNPolicy`); only the cloud is the team's."""

    name = "team_dgcnn"

    def cloud(self, obs: dict) -> tuple[CompactCloud, np.ndarray | None]:
        """(the compact cloud the net scores, the dead-end mask on its frontier rows or None)."""
        allowed = tour_cost = None
        if self.dead_ends or self.config.tour_feature:
            if self._env is None:
                raise ConfigError(
                    "team_dgcnn reads the dead-end mask and the tour channel from the environment: call "
                    "reset(env) with a TeamExploreEnv before act()"
                )
            allowed, tour_cost = decision_inputs(self._env, self.config, self.dead_ends)
        return team_cloud(self.net, obs, tour_cost, allowed)


def make_team_dgcnn(
    checkpoint: str | None = None, device: str = "cpu", dead_ends: bool | None = None
) -> TeamDGCNNPolicy:
    return TeamDGCNNPolicy(checkpoint=checkpoint, device=device, dead_ends=dead_ends)


__all__ = [
    "TEAM_POINT_ROW",
    "TeamDGCNNPolicy",
    "make_team_dgcnn",
    "team_cloud",
    "team_points_of",
    "with_team_points",
]
