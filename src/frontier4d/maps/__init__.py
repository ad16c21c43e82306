"""Maps: the ground-truth :class:`OccupancyMap`, loaders for every supported format, the procedural
floor-plan generator and map-spec resolution (paper Sec. V-A: HouseExpo at 16 px/m)."""

from frontier4d.maps.generator import generate_floorplan
from frontier4d.maps.images import resample_obstacles
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.maps.specs import KINDS, data_dir, infer_kind, load_map, resolve_map_specs

__all__ = [
    "KINDS",
    "OccupancyMap",
    "data_dir",
    "generate_floorplan",
    "infer_kind",
    "load_map",
    "resample_obstacles",
    "resolve_map_specs",
]
