"""The real-buildings evaluation (issue 27): real robot maps, three sensors, the settings for real maps.

Maps (:func:`real_building_maps`, those present in the data folder): the two real-robot SLAM maps of
``real_slam/`` (``brsu-c069``, a 100 m^2 lab; ``wrs20-arena``), the MIT basement SLAM map of
``mit_basement_range_libc/`` (0.05 m/px, 556 m^2 reachable) and the KTH MapEx floor :data:`REAL_KTH`.
None of them is trained or tuned on.

Settings: :meth:`frontier4d.config.EnvConfig.real_map` (success = 95% of the *nearby observable* free
cells, the sliver and minimum-size frontier rules, the tracker's lattice escape, 32,768 points, 6,000
decisions, what a KTH floor needs), under each sensor of :data:`SENSORS`: the paper's 2 m / 180-degree
laser, a 360-degree 3.5 m lidar and a 360-degree 8 m lidar. Policies :data:`POLICIES` (greedy, stour,
dgcnn when its weights are shipped).

``OUT/real_buildings/<sensor>/`` is one evaluation folder per sensor (``episodes.csv``, ``summary.*``,
the paired comparison with greedy in ``summary.md``), and ``OUT/oracle_real_buildings/<sensor>/`` its
oracle tours and path / oracle ratios (``frontier4d reproduce``, step 6).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from frontier4d.config import EnvConfig

SENSORS: tuple[tuple[str, float, float], ...] = (
    ("paper_2m_180", 180.0, 2.0),
    ("lidar_3.5m_360", 360.0, 3.5),
    ("lidar_8m_360", 360.0, 8.0),
)
"""(folder name, laser FOV deg, laser range m) of the three sensors."""

POLICIES: tuple[str, ...] = ("greedy", "stour", "dgcnn")
"""The policies of the step (dgcnn is skipped when its weights are not shipped)."""


SCALABILITY_KTH: tuple[str, ...] = ("50052751", "50052748", "50052753")
"""Three KTH MapEx floors: the two smallest distinct ones (25.6 x 78.6 m and 43.5 x 85.7 m), and a
second floor of the first's building (25.6 x 78.6 m). The largest part of a floor that a 0.15 m
robot can reach (where the starts are drawn) holds about 92% / 27% / 69% of its free space: the
second floor's starts stay in one wing, so the third is the better test of a large reachable area."""


REAL_KTH: tuple[str, ...] = ("50052748",)
"""The KTH MapEx floor of the step: the scalability step's floor whose episodes cost least (its
reachable wing, 43.5 x 85.7 m overall, explored in ~500-900 decisions); the other two floors of
:data:`SCALABILITY_KTH` cost 2-4 times as much per episode each, more than the step's hour of CPU time
(three sensors, three policies, four paired starts, the oracle) allows."""


def real_building_maps(data: Path) -> tuple[str, ...]:
    """The map specs of the step that exist under the data folder ``data`` (module docstring)."""
    specs: list[str] = []
    for rel in ("real_slam/brsu-c069/map.yaml", "real_slam/wrs20-arena/map.yaml"):
        if (data / rel).is_file():
            specs.append(str(data / rel))
    mit = data / "mit_basement_range_libc" / "basement_hallways_5cm.png"
    if mit.is_file():
        specs.append(f"image:{mit}")
    specs += [str(data / "kth_mapex" / k) for k in REAL_KTH if (data / "kth_mapex" / k).is_dir()]
    return tuple(specs)


def sensor_env(fov_deg: float, range_m: float) -> EnvConfig:
    """:meth:`EnvConfig.real_map` with this laser and 6,000 decisions (what a KTH floor needs; an episode
    that ends sooner is the same)."""
    base = EnvConfig.real_map(max_decisions=6000)
    sim = dataclasses.replace(base.sim, laser_fov_deg=float(fov_deg), laser_range_m=float(range_m))
    return dataclasses.replace(base, sim=sim).validate()
