"""The simulator: padded ground truth, belief map, laser (numba + numpy reference), motion, start
rotation scan and the robot-start frame (paper Sec. IV-A, V-A, Table 1). See :mod:`.simulator`."""

from frontier4d.sim.frames import Frame2D
from frontier4d.sim.raycast import dilate_disc, disc_offsets, label_components, scan_numba, trace_ray
from frontier4d.sim.sim_reference import scan_numpy, trace_rays_numpy
from frontier4d.sim.simulator import Simulator, StepResult

__all__ = [
    "Frame2D",
    "Simulator",
    "StepResult",
    "dilate_disc",
    "disc_offsets",
    "label_components",
    "scan_numba",
    "scan_numpy",
    "trace_ray",
    "trace_rays_numpy",
]
