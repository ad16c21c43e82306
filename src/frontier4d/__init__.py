"""frontier4d: learned frontier-based robot exploration with 4D point-cloud observations.

Implements (and extends) Li et al., "Learning Robot Exploration Strategy with 4D Point-Clouds-like
Information as Observations": a HouseExpo-style simulator, the modified Dijkstra state (Algorithm 1),
a DGCNN Q-network trained with double DQN, classical baselines and the paper's evaluation protocol.

Data flows one way: ``maps -> sim -> mapping -> agents -> planning -> sim``.
"""

from frontier4d._numba_cache import purge_stale_caches
from frontier4d.errors import Frontier4DError, MapError
from frontier4d.registration import register_envs

purge_stale_caches()  # before any jitted module loads a cache built from older sources
register_envs()  # gymnasium.make("frontier4d/Explore-v0") works after `import frontier4d`

__version__ = "0.1.0"
__all__ = ["Frontier4DError", "MapError", "__version__"]
