"""Belief map -> state: C-space map, modified Dijkstra (paper Algorithm 1), frontier / obstacle sets,
frontier groups and the 4D point cloud X_t (paper Sec. IV-B)."""

from frontier4d.mapping.dial import dial_dijkstra, distances_between, geodesic_distances
from frontier4d.mapping.dijkstra import DijkstraResult, frontier_flags, label_cells, modified_dijkstra
from frontier4d.mapping.state import FrontierState, build_state, frame_function
from frontier4d.mapping.walkable import disc_offsets, nearest_walkable, walkable_map

__all__ = [
    "DijkstraResult",
    "FrontierState",
    "build_state",
    "dial_dijkstra",
    "disc_offsets",
    "distances_between",
    "frame_function",
    "frontier_flags",
    "geodesic_distances",
    "label_cells",
    "modified_dijkstra",
    "nearest_walkable",
    "walkable_map",
]
