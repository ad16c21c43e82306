"""A full-knowledge reference for teams: a min-max K-tour over the oracle's viewpoints (issue 29, item 5).

The single-robot oracle (:func:`frontier4d.planning.coverage.oracle_tour`) picks, from robot 0's start,
lattice viewpoints from which the laser sees 95% of the free space, and an open tour through them. For a team
the same viewpoints are split among the robots, each robot driving from its own start to a run of
consecutive viewpoints of that tour (Frederickson, Hecht and Kim 1978's tour splitting, for open paths
and K depots): for every order of the robots, a dynamic programme over the cut points minimises the
longest robot path (each run may be driven in either direction), then every robot's run is reordered
by the oracle's own 2-opt + or-opt from its start (:func:`~frontier4d.planning.coverage.open_tsp`), kept
only where that is shorter than the run in the tour's order.
Geodesic distances are on the ground-truth C-space, as the oracle's.

Like the single oracle it is a heuristic solution of an offline problem (an upper bound on the best
min-max split of these viewpoints, and the teammates' own start scans are not credited), so it is a
near-lower bound for online teams, which may beat it. ``python -m frontier4d.team.oracle DIR`` writes
``DIR/team_oracle.csv`` for the starts of a team evaluation folder (its ``team_run.json``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.config import EnvConfig, SimConfig, from_dict
from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import csv_cell
from frontier4d.grid import world_to_grid
from frontier4d.mapping import distances_between
from frontier4d.maps import load_map
from frontier4d.planning.coverage import open_tsp, oracle_tour
from frontier4d.sim import Simulator
from frontier4d.team.env import TeamConfig
from frontier4d.team.evaluate import TEAM_RUN_JSON, build_team_jobs, read_team_record, write_team_summary

TEAM_ORACLE_CSV = "team_oracle.csv"
TEAM_ORACLE_COLUMNS = ("map", "robots", "trial", "makespan_m", "single_m", "n_viewpoints", "wall_s")


def split_open_tour(d_start: np.ndarray, d_tour: np.ndarray) -> tuple[float, list[tuple[int, int, int]]]:
    """Split a sequence of ``n`` viewpoints (tour order) into runs of consecutive viewpoints, one per
    robot (some may be empty), minimising the longest robot path.

    ``d_start[r, i]``: robot ``r``'s start -> viewpoint ``i``; ``d_tour[i, j]``: viewpoint distances (the
    tour order is the index order). Returns (the longest path, ``[(robot, first, end), ...]`` the
    half-open runs in tour order)."""
    k, n = d_start.shape
    step = np.array([d_tour[i, i + 1] for i in range(n - 1)]) if n > 1 else np.zeros(0)
    cum = np.concatenate([[0.0], np.cumsum(step)])  # cum[j] - cum[i]: the run i..j along the tour
    best = (np.inf, [])
    for order in itertools.permutations(range(k)):
        # f[s][j]: the best longest path of the first s robots (in this order) covering viewpoints 0..j-1
        f = np.full((k + 1, n + 1), np.inf)
        cut = np.zeros((k + 1, n + 1), dtype=np.int64)
        f[0, 0] = 0.0
        for s, r in enumerate(order, 1):
            f[s, 0] = f[s - 1, 0]
            for j in range(1, n + 1):
                i = np.arange(j + 1)
                first = np.minimum(i, j - 1)
                enter = np.minimum(d_start[r, first], d_start[r, j - 1])  # driven forwards or backwards
                run = np.where(i < j, enter + cum[j - 1] - cum[first], 0.0)
                total = np.maximum(f[s - 1, : j + 1], run)
                a = int(np.argmin(total))
                f[s, j], cut[s, j] = total[a], a
        if f[k, n] < best[0] - 1e-9:
            runs, j = [], n
            for s in range(k, 0, -1):
                i = int(cut[s, j])
                runs.append((order[s - 1], i, j))
                j = i
            best = (float(f[k, n]), runs[::-1])
    return best


def team_oracle(
    occ_map: Any,
    start_poses: list,
    sim_config: SimConfig | None = None,
    coverage: float = 0.95,
    tour: Any = None,
) -> dict[str, Any]:
    """The team reference from ``start_poses`` (map frame; robot 0's is the oracle's start): ``makespan_m``
    (the longest robot path), ``single_m`` (the oracle's own tour length), ``paths_m`` per robot and
    ``n_viewpoints``. ``tour``: the oracle's tour from robot 0's start, when already planned."""
    t0 = time.perf_counter()
    sim_config = sim_config if sim_config is not None else SimConfig()
    if tour is None:
        tour = oracle_tour(occ_map, start_poses[0], sim_config, coverage)
    sim = Simulator(
        occ_map, dataclasses.replace(sim_config, laser_noise_sigma_m=0.0), np.random.default_rng(0)
    )
    res = sim.resolution_m
    k = len(start_poses)
    starts = [world_to_grid(*sim.check_start_pose(p)[:2], res) for p in start_poses]
    vx, vy = sim.map_to_sim(tour.tour_xy[:, 0], tour.tour_xy[:, 1]) if len(tour.tour_xy) else ([], [])
    views = [world_to_grid(x, y, res) for x, y in zip(np.atleast_1d(vx), np.atleast_1d(vy), strict=True)]
    n = len(views)
    if n == 0:
        return {"makespan_m": 0.0, "single_m": tour.length_m, "paths_m": [0.0] * k, "n_viewpoints": 0}
    d = distances_between(sim.cspace_free, np.asarray(starts + views, dtype=np.int64))
    d = np.minimum(d, d.T) * res
    longest, runs = split_open_tour(d[:k, k:], d[k:, k:])
    paths = [0.0] * k
    for r, i, j in runs:
        if j <= i:
            continue
        nodes = [r] + [k + v for v in range(i, j)]
        _, length = open_tsp(d[np.ix_(nodes, nodes)])
        # the run in the tour's own order (the better direction) when the reordering is no shorter
        along = float(sum(d[k + v, k + v + 1] for v in range(i, j - 1)))
        in_order = min(d[r, k + i], d[r, k + j - 1]) + along
        paths[r] = float(min(length, in_order))
    return {
        "makespan_m": max(paths),
        "split_m": longest,
        "single_m": float(tour.length_m),
        "paths_m": paths,
        "n_viewpoints": n,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def run_team_oracle(eval_dir: str | Path) -> Path:
    """``team_oracle.csv`` for every (map, trial, team size) of a team evaluation folder, from the starts
    its episodes used; then its summary is rewritten with the ``vs_oracle`` ratios."""
    folder = Path(eval_dir)
    rec = read_team_record(folder / TEAM_RUN_JSON)
    cfg = from_dict(EnvConfig, rec["env_config"])
    team = TeamConfig(**rec["team_config"])
    maps = {}
    for name, spec in rec["maps"].items():
        if spec is None:
            raise ConfigError(f"map {name!r} of {folder} was given as an object; the oracle needs its file")
        maps[name] = load_map(spec, meter2pixel=cfg.sim.meter2pixel)
    robots = list(rec["robots"])
    jobs = build_team_jobs(
        maps, [rec["policies"][0]], [max(robots)], int(rec["trials"]), int(rec["seed"]), cfg, team
    )
    out = folder / TEAM_ORACLE_CSV
    with open(out, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(TEAM_ORACLE_COLUMNS)
        for job in jobs:
            occ, goal = maps[job.map_name], cfg.explored_ratio_goal
            tour = oracle_tour(occ, job.start_poses[0], cfg.sim, goal)
            for k in robots:
                o = team_oracle(occ, list(job.start_poses[:k]), cfg.sim, goal, tour)
                w.writerow(
                    [
                        csv_cell(v)
                        for v in (
                            job.map_name,
                            k,
                            job.trial,
                            o["makespan_m"],
                            o["single_m"],
                            o["n_viewpoints"],
                            o.get("wall_s"),
                        )
                    ]
                )
                f.flush()
                print(
                    f"{job.map_name[:10]} K={k} t={job.trial}: {o['makespan_m']:.1f} m "
                    f"(one robot: {o['single_m']:.1f} m)",
                    flush=True,
                )
    write_team_summary(folder)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m frontier4d.team.oracle", description=__doc__.split("\n\n")[0])
    p.add_argument("eval_dir", metavar="DIR", help="a team evaluation folder (frontier4d evaluate --robots)")
    a = p.parse_args(argv)
    print(run_team_oracle(a.eval_dir))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
