"""Named configurations of the DGCNN frontier Q-network (paper Sec. IV-C, Fig. 3).

A :class:`NetConfig` describes the net: its layers and its input channels. ``"paper"`` is the faithful
architecture: four EdgeConv layers of width 64 with a dynamic kNN graph recomputed in feature space in
every layer (as in DGCNN, Wang et al. 2019), a 1024-wide global descriptor and a 256-256-128 head.
``"default"`` is the fast variant measured in ``frontier4d bench net`` and NOTES-performance.md: 32x4
EdgeConv, global 128, head 64-32, one spatial kNN graph on (x, y) shared by every layer, and the
observation voxel-down-sampled to 0.25 m before the network sees it. ``"group"`` is ``"default"`` plus
the group-size input channel (``group_feature``). ``"tour"`` adds the tour channel (:class:`TourChannel`)
of whole frontier groups, with its skip weight starting at 8; ``"tour-committed"`` is the same net whose
channel gives every row its own value, committed to the previous goal, and ``"tour-pieces"`` the same
over pieces of the groups (the shipped weights' channel). Which tour fills the channel is named by
:attr:`TourChannel.tour` and its parameters are the tour planner's; how the policy reads the scores
(:attr:`NetConfig.action_mask`, the dead-end rules) is not a part of the net's shape either.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from frontier4d.config import check_field_types, check_fields, is_real, number_tuple
from frontier4d.errors import ConfigError

ACTION_MASKS: tuple[str | None, ...] = (None, "dead_ends")
"""The values of :attr:`NetConfig.action_mask`."""


@dataclass(frozen=True)
class TourChannel:
    """One more input channel per point: for a frontier point, how many metres longer the open tour of the
    tour planner ``tour`` is when it visits the point's stop first than its best tour
    (:func:`frontier4d.planning.tours.tour_cost_rows`; 0 for the tour's own choice, the cap for the stops
    the tour does not consider), mapped by :func:`frontier4d.nets.cloud.tour_channel`; 0 for an obstacle
    point. An extension of the paper's input: it hands the net the geodesic distances *between* frontier
    groups (the tour order), which a max over spatial neighbours cannot see. The observation must carry
    ``tour_cost`` (the ``dgcnn`` policy, ``frontier4d imitate`` and the DQN learner add it from the bound
    environment; :func:`frontier4d.policies.dgcnn.decision_inputs`)."""

    tour: str = "dtour"
    """The fair tour planner whose costs the channel holds, by its policy name; its parameters are the
    planner's (:data:`frontier4d.policies.dgcnn.CHANNEL_TOURS`): ``dtour``, one value per frontier group;
    ``ctour``, every row its own value (the tour that starts at that very row, committed to the previous
    decision's goal, which the policy reads off its environment); ``stour``, the ``ctour`` whose stops are
    pieces of the groups."""
    prior: float = 0.0
    """The initial value of the learned weight ``w`` of a skip connection from the channel to the output,
    ``Q_i = head_i - w * tour_channel_i``. A large value starts the net out ranking the stops as the tour
    does, leaving the layers to learn where to depart from it; 0 leaves the channel to the EdgeConv layers
    alone. The learned ``w`` is saved with the weights."""

    def validate(self) -> TourChannel:
        check_field_types(self)
        if not self.tour:
            raise ConfigError("TourChannel.tour must name a tour planner, got ''")
        if not math.isfinite(self.prior):
            raise ConfigError(f"TourChannel.prior must be a finite number, got {self.prior}")
        return self

    @classmethod
    def from_dict(cls, data: dict) -> TourChannel:
        check_fields(cls, data)
        return cls(**data).validate()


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
    tour_channel: TourChannel | None = None
    """The tour input channel (:class:`TourChannel`: which tour's costs it holds, its skip weight's start),
    or None for none."""
    action_mask: str | None = None
    """Which frontier rows the policy may choose from the net's scores, not part of the net's shape:
    None = every frontier row; ``"dead_ends"`` = the rows the fair dead-end rules keep (their parameters
    are the rules', :data:`frontier4d.planning.deadends.DEFAULT_RULES`;
    :func:`~frontier4d.planning.deadends.allowed_frontier_rows`): the net was trained choosing among
    those only, and the ``dgcnn`` policy masks the others."""

    @property
    def tour_feature(self) -> bool:
        """True when the net reads a tour channel (``tour_channel`` is set)."""
        return self.tour_channel is not None

    @property
    def tour_prior(self) -> float:
        """The tour channel's skip weight's starting value (``tour_channel.prior``; 0 without a channel)."""
        return 0.0 if self.tour_channel is None else self.tour_channel.prior

    @property
    def masks_dead_ends(self) -> bool:
        """True when the policy chooses only among the rows the dead-end rules keep (``action_mask``)."""
        return self.action_mask == "dead_ends"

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
        if self.tour_channel is not None:
            if not isinstance(self.tour_channel, TourChannel):
                raise ConfigError(
                    f"NetConfig.tour_channel must be a TourChannel or None, got {self.tour_channel!r}"
                )
            self.tour_channel.validate()
        if self.action_mask not in ACTION_MASKS:
            masks = ", ".join(map(repr, ACTION_MASKS))
            raise ConfigError(f"NetConfig.action_mask must be one of {masks}, got {self.action_mask!r}")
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
        """The config of a dict of :meth:`to_dict`; the keys of sidecars and run folders written before the
        channel was a :class:`TourChannel` (``tour_feature``, ``tour_prior``, ``tour_commit_m``,
        ``tour_split_m``, ``dead_ends``) are read as the fields they became (:func:`translate_legacy`)."""
        kw = translate_legacy(data) if isinstance(data, dict) else data
        check_fields(cls, kw)
        kw = dict(kw)
        for key in ("edge_widths", "head_widths"):
            if key in kw:
                kw[key] = number_tuple(f"{cls.__name__}.{key}", kw[key])
        if isinstance(kw.get("tour_channel"), dict):
            kw["tour_channel"] = TourChannel.from_dict(kw["tour_channel"])
        return cls(**kw).validate()


LEGACY_KEYS = ("tour_feature", "tour_prior", "tour_commit_m", "tour_split_m", "dead_ends")
"""The keys of the net configs written before :class:`TourChannel`: the channel's flag, its prior, the
parameters of its tour, and the dead-end mask's flag."""

LEGACY_CHANNEL_TOURS: dict[tuple[float, float], str] = {
    (0.0, 0.0): "dtour",
    (1.0, 0.0): "ctour",
    (1.0, 2.0): "stour",
}
"""What the legacy ``(tour_commit_m, tour_split_m)`` of a tour channel meant: the ``dtour`` tour with that
commitment and split, which is the tour planner of this name."""


def translate_legacy(data: dict) -> dict:
    """``data`` with the :data:`LEGACY_KEYS` replaced by ``tour_channel`` and ``action_mask`` (``data``
    itself when it has none). A legacy channel whose commitment and split are no tour planner's is a
    ConfigError."""
    if not any(key in data for key in LEGACY_KEYS):
        return data
    out = {k: v for k, v in data.items() if k not in LEGACY_KEYS}
    if data.get("tour_feature", False) is True:
        params = (data.get("tour_commit_m", 0.0), data.get("tour_split_m", 0.0))
        if not all(is_real(v) for v in params) or tuple(map(float, params)) not in LEGACY_CHANNEL_TOURS:
            known = "; ".join(f"{n}: {c!r}, {s!r}" for (c, s), n in LEGACY_CHANNEL_TOURS.items())
            raise ConfigError(
                f"NetConfig: a tour channel with tour_commit_m={params[0]!r}, tour_split_m={params[1]!r} is "
                f"no tour planner's (the channels with these fields were: {known})"
            )
        tour = LEGACY_CHANNEL_TOURS[tuple(map(float, params))]
        out["tour_channel"] = {"tour": tour, "prior": data.get("tour_prior", 0.0)}
    if data.get("dead_ends", False) is True:
        out["action_mask"] = "dead_ends"
    return out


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
    "tour": NetConfig(group_feature=True, tour_channel=TourChannel("dtour", prior=8.0)),
    "tour-committed": NetConfig(group_feature=True, tour_channel=TourChannel("ctour", prior=8.0)),
    "tour-pieces": NetConfig(group_feature=True, tour_channel=TourChannel("stour", prior=8.0)),
}


def get_net_config(name: str) -> NetConfig:
    """The named configuration (a key of :data:`NET_CONFIGS`); unknown names are a ConfigError."""
    if name not in NET_CONFIGS:
        raise ConfigError(f"unknown net config {name!r}; available: {', '.join(sorted(NET_CONFIGS))}")
    return NET_CONFIGS[name]
