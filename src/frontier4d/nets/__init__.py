"""The DGCNN frontier Q-network (paper Sec. IV-C): EdgeConv layers, dense masked kNN, named configs."""

from frontier4d.nets.cloud import (
    CompactCloud,
    PackedBatch,
    collate,
    compact_from_obs,
    obs_action,
    pack,
    segment_argmax,
    voxel_keep,
)
from frontier4d.nets.knn import gather_neighbours, knn, spatial_knn
from frontier4d.nets.netconfig import NET_CONFIGS, NetConfig, TourChannel, get_net_config
from frontier4d.nets.qnet import EdgeConv, FrontierQNet, greedy_actions, masked_max, normalise_points

__all__ = [
    "NET_CONFIGS",
    "CompactCloud",
    "EdgeConv",
    "FrontierQNet",
    "NetConfig",
    "PackedBatch",
    "TourChannel",
    "collate",
    "compact_from_obs",
    "pack",
    "segment_argmax",
    "spatial_knn",
    "gather_neighbours",
    "get_net_config",
    "greedy_actions",
    "knn",
    "masked_max",
    "normalise_points",
    "obs_action",
    "voxel_keep",
]
