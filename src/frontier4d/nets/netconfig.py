"""Named configurations of the DGCNN frontier Q-network (paper Sec. IV-C, Fig. 3).

``"paper"`` is the faithful architecture: four EdgeConv layers of width 64 with a dynamic kNN graph
recomputed in feature space in every layer (as in DGCNN, Wang et al. 2019), a 1024-wide global
descriptor and a 256-256-128 head. ``"default"`` is the fast variant measured in
``frontier4d bench net`` and NOTES-performance.md: 32x4 EdgeConv, global 128, head 64-32, one spatial kNN
graph on (x, y) shared by every layer, and the observation voxel-down-sampled to 0.25 m before the
network sees it. ``"group"`` is ``"default"`` plus the group-size input channel (``group_feature``): the
architecture of the ``dgcnn`` weights shipped up to session 7. ``"tour"`` adds the tour channel with its
skip weight starting at 8 (``tour_feature``, ``tour_prior``): the architecture of the shipped weights
since session 8 (they also carry ``dead_ends``, which is how the policy reads the scores, not a part of
the net; DQN training acts on every frontier row unless ``frontier4d train --dead-ends`` sets it).
``"ctour"`` is ``"tour"`` whose channel is the committed tour's (``tour_commit_m``, one value per row):
the same net, reading the inputs of the ``ctour`` teacher.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from frontier4d.config import check_field_types, check_fields, number_tuple
from frontier4d.errors import ConfigError


@dataclass(frozen=True)
class NetConfig:
    """Architecture of :class:`frontier4d.nets.FrontierQNet`; every field is saved with checkpoints."""

    k: int = 20
    """Neighbours per point in each EdgeConv graph (DGCNN default 20); fewer valid points is fine."""
    edge_widths: tuple[int, ...] = (32, 32, 32, 32)
    """Output width of each EdgeConv layer (paper: 4 layers of 64)."""
    global_width: int = 128
    """Width of the MLP before the max-pool that makes the 1-D global descriptor (paper: 1024)."""
    head_widths: tuple[int, ...] = (64, 32)
    """Hidden widths of the per-frontier-point head; a final linear layer gives one Q-value."""
    dynamic_graph: bool = False
    """True: recompute kNN in each layer's input feature space (DGCNN); False: one (x, y) graph for all."""
    max_identity: bool = True
    """Evaluate EdgeConv through the exact max identity (project first, gather after); False = naive."""
    negative_slope: float = 0.2
    """LeakyReLU slope after every linear layer except the last (DGCNN: 0.2)."""
    coord_scale_m: float = 8.0
    """Coordinates and distances are divided by this many metres before the first layer."""
    voxel_size_m: float | None = 0.25
    """Voxel down-sampling applied to the observation before the net (None = every contour cell)."""
    group_feature: bool = False
    """Add a fifth input channel to every point: ``log2(1 + group size) / 4`` for a frontier point (its
    8-connected frontier group's cell count, the observation's ``group_size``), 0 for an obstacle point.
    An extension of the paper's 4-D input: a max over neighbours cannot count, so without it the net
    cannot tell a large frontier from a sliver of a few cells."""
    tour_feature: bool = False
    """Add an input channel (after the group channel) to every point: for a frontier point, how much
    longer in metres the ``dtour`` tour is when it visits the point's group first than the best tour
    (:func:`frontier4d.planning.tours.tour_cost_rows`; 0 for the tour's own choice, the cap for groups the
    tour does not consider), mapped by :func:`frontier4d.nets.cloud.tour_channel`; 0 for an obstacle
    point. An extension of the paper's input: it hands the net the geodesic distances *between* frontier
    groups (the tour order), which a max over spatial neighbours cannot see. The observation must carry
    ``tour_cost`` (the ``dgcnn`` policy and ``frontier4d imitate`` add it from the bound environment;
    :func:`frontier4d.policies.dgcnn.decision_inputs`)."""
    tour_prior: float = 0.0
    """With ``tour_feature``: the initial value of the learned weight ``w`` of a skip connection from the
    tour channel to the output, ``Q_i = head_i - w * tour_channel_i``. A large value starts the net out
    ranking the groups as the tour does, leaving the layers to learn where to depart from it; 0 leaves
    the channel to the EdgeConv layers alone. The learned ``w`` is saved with the weights."""
    tour_commit_m: float = 0.0
    """With ``tour_feature``, how the channel is computed, not part of the net's shape: the channel's
    tour commits this many metres to the previous decision's goal (``TourConfig.commit_m`` on the
    ``dtour`` tour; :func:`frontier4d.policies.dgcnn.channel_tour_config`). 0 is the plain ``dtour``
    channel, one value per frontier group; > 0 gives every row its own value (the tour that starts at
    that very row), and the policy reads the last goal off its environment."""
    tour_split_m: float = 0.0
    """With ``tour_feature``, how the channel is computed, not part of the net's shape: the channel's
    tour cuts the frontier groups into pieces of at most this many metres (``TourConfig.split_m``, the
    ``stour`` tour); each row then reads the tour that visits its piece first. 0 = whole groups."""
    dead_ends: bool = False
    """How the policy reads the scores, not part of the net: True = the net was trained to choose only
    among the frontier points that the fair dead-end rules keep (:mod:`frontier4d.planning.deadends`,
    :func:`~frontier4d.planning.deadends.env_allowed_rows`), and the ``dgcnn`` policy masks the others."""

    @property
    def in_channels(self) -> int:
        """Input channels per point: 4 (x, y, b, d), plus the group channel when ``group_feature``, plus
        the tour channel when ``tour_feature``."""
        return 4 + int(self.group_feature) + int(self.tour_feature)

    def validate(self) -> NetConfig:
        check_field_types(self)
        if self.k < 1:
            raise ConfigError(f"NetConfig.k must be >= 1, got {self.k}")
        if len(self.edge_widths) < 1 or min(self.edge_widths) < 1:
            raise ConfigError(f"NetConfig.edge_widths must be positive widths, got {self.edge_widths}")
        if self.global_width < 1 or (self.head_widths and min(self.head_widths) < 1):
            raise ConfigError("NetConfig.global_width and head_widths must be positive")
        if not self.coord_scale_m > 0:
            raise ConfigError(f"NetConfig.coord_scale_m must be > 0, got {self.coord_scale_m}")
        if self.voxel_size_m is not None and not self.voxel_size_m > 0:
            raise ConfigError(f"NetConfig.voxel_size_m must be > 0 or None, got {self.voxel_size_m}")
        if not math.isfinite(self.tour_prior):
            raise ConfigError(f"NetConfig.tour_prior must be a finite number, got {self.tour_prior}")
        if not (math.isfinite(self.tour_commit_m) and self.tour_commit_m >= 0):
            raise ConfigError(f"NetConfig.tour_commit_m must be finite and >= 0, got {self.tour_commit_m}")
        if not (math.isfinite(self.tour_split_m) and self.tour_split_m >= 0):
            raise ConfigError(f"NetConfig.tour_split_m must be finite and >= 0, got {self.tour_split_m}")
        if not 0 <= self.negative_slope < 1:
            raise ConfigError(f"NetConfig.negative_slope must be in [0, 1), got {self.negative_slope}")
        return self

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["edge_widths"] = list(self.edge_widths)
        d["head_widths"] = list(self.head_widths)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> NetConfig:
        check_fields(cls, data)
        kw = dict(data)
        for key in ("edge_widths", "head_widths"):
            if key in kw:
                kw[key] = number_tuple(f"{cls.__name__}.{key}", kw[key])
        return cls(**kw).validate()


NET_CONFIGS: dict[str, NetConfig] = {
    "paper": NetConfig(
        k=20,
        edge_widths=(64, 64, 64, 64),
        global_width=1024,
        head_widths=(256, 256, 128),
        dynamic_graph=True,
        voxel_size_m=None,
    ),
    "default": NetConfig(),
    "group": NetConfig(group_feature=True),
    "tour": NetConfig(group_feature=True, tour_feature=True, tour_prior=8.0),
    "ctour": NetConfig(group_feature=True, tour_feature=True, tour_prior=8.0, tour_commit_m=1.0),
    "stour": NetConfig(
        group_feature=True, tour_feature=True, tour_prior=8.0, tour_commit_m=1.0, tour_split_m=2.0
    ),
}


def get_net_config(name: str) -> NetConfig:
    """The named configuration (a key of :data:`NET_CONFIGS`); unknown names are a ConfigError."""
    if name not in NET_CONFIGS:
        raise ConfigError(f"unknown net config {name!r}; available: {', '.join(sorted(NET_CONFIGS))}")
    return NET_CONFIGS[name]
