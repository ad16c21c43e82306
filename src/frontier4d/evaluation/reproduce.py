"""``frontier4d reproduce``: regenerate every results table and figure, one resumable sub-folder each.

In order (``OUT`` is ``--out``, e.g. ``docs/results``):

1. ``OUT/houseexpo4/``: the paper's comparison protocol (Sec. V-B) on its four HouseExpo test maps
   (:data:`HOUSEEXPO4`), every available policy, 100 trials each, seed 0 (``episodes.csv``, ``summary.*``,
   ``figures/``).
2. ``OUT/houseexpo_test37/``: the 37 HouseExpo test-split PNG maps shipped in the data folder (split column
   ``in_map_id_test`` of ``houseexpo/index.csv``), 10 trials each.
3. ``OUT/scalability_maps/``: larger maps (paper Sec. V-C): the HouseExpo test maps
   :data:`SCALABILITY_HOUSEEXPO`, 10 trials each.
   ``OUT/scalability_kth/``: three KTH MapEx campus floors (:data:`SCALABILITY_KTH`, resampled to 16 px/m),
   3 trials each, with the episode limits of :data:`KTH_ENV_LIMITS` (a floor needs thousands of decisions
   and tens of thousands of cloud points; the defaults stop greedy at ~60% explored). Both
   steps run :data:`SCALABILITY_POLICIES` only, as the paper's Sec. V-C (the learned frontier policy
   against greedy and cost, plus ``tour``, ``dtour``, ``ctour`` and ``stour``); ``random``, ``weight``
   and ``cnn`` are left out.
   ``OUT/dungeon_test/``: out of distribution, 20 DungeonMaps test maps (:data:`DUNGEON_TEST`, the
   procedural maps of Chen et al. and ARiADNE), 3 trials each, the same policies.
4. ``OUT/oracle_<set>/``: the oracle tour (:mod:`frontier4d.evaluation.oracle`) for the same starts as each of
   the five evaluations, and the path / oracle ratio table of that evaluation.
5. ``OUT/scalability_timing/``: decision time and memory against generated map size
   (:mod:`frontier4d.evaluation.scalability`) for greedy, tour, dtour, ctour, stour and, when its weights are
   shipped, dgcnn.
6. ``OUT/real_buildings/<sensor>/`` (run with the evaluations of step 3, its oracle with step 4): the real
   robot maps of the data folder under three sensors with the settings for real maps
   (:mod:`frontier4d.evaluation.real_buildings`), greedy, stour and dgcnn, 4 trials each; ``--quick`` runs
   the first sensor only.

"Every available policy" = the classic ``greedy``, ``tour``, ``dtour``, ``ctour``, ``stour``, ``cost`` and
``random``, plus each registered learned policy whose shipped weights exist (``dgcnn``, ``weight``, ``cnn``:
``frontier4d/weights/<name>.safetensors``); a learned policy without shipped weights is skipped and said
so (in the log and in ``OUT/reproduce.json``). Each step is resumable
(finished episodes, tours and sizes are skipped), so re-running the command continues an interrupted run.
``--quick`` runs every step on the first map of each set, one trial, episodes cut at 30 decisions,
and small timing sizes: a check that takes a few minutes, whose numbers are not the results. Map sets
are injectable (:class:`MapSets`, ``--maps-override``) for tests.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from frontier4d.config import EnvConfig
from frontier4d.errors import CheckpointError, ConfigError, MapError
from frontier4d.evaluation.figures import make_figures
from frontier4d.evaluation.harness import evaluate
from frontier4d.evaluation.jobs import Backend, load_maps, policy_names
from frontier4d.evaluation.oracle import ratio_table, run_oracle
from frontier4d.evaluation.ray_pool import checked_address
from frontier4d.evaluation.real_buildings import POLICIES as REAL_POLICIES
from frontier4d.evaluation.real_buildings import SCALABILITY_KTH, real_building_maps, sensor_env
from frontier4d.evaluation.real_buildings import SENSORS as REAL_SENSORS
from frontier4d.evaluation.records import output_folder
from frontier4d.evaluation.scalability import check_resume, scalability_study
from frontier4d.evaluation.summary import summarize
from frontier4d.maps import data_dir
from frontier4d.policies import available_policies, make_policy
from frontier4d.runs import git_commit

HOUSEEXPO4: tuple[str, ...] = (
    "98740d07ac93abcc3f7db3390f68b18d",
    "c4febc84d0497ead45859309bd66ac6a",
    "3cfee30bae02d032b984d648b49ec944",
    "49a664d991bafab199873aa1176efb64",
)
"""The four HouseExpo test maps of the paper-protocol comparison (ids in ``houseexpo/png_100ppm``)."""
SCALABILITY_HOUSEEXPO: tuple[str, ...] = (
    "4244ce9026a4eb5e1dff61d805612849",
    "c4513f5dfd084681ed2d0c24e85b9cf7",
)
DUNGEON_TEST: tuple[str, ...] = (
    "img_10000",
    "img_10261",
    "img_10522",
    "img_10783",
    "img_11044",
    "img_6087",
    "img_6348",
    "img_6609",
    "img_6870",
    "img_7131",
    "img_7392",
    "img_7653",
    "img_7914",
    "img_8175",
    "img_8436",
    "img_8697",
    "img_8958",
    "img_9219",
    "img_9480",
    "img_9741",
)
"""Every 261st file of the DungeonMaps test split in name order (``dungeon_maps/test/<name>.png``, 640x480
px at 0.05 m/px: 32 x 24 m), 20 maps: procedural rooms and corridors no frontier4d policy was trained
or tuned on."""
KTH_ENV_LIMITS: dict[str, int] = {"max_decisions": 6000, "max_points": 32768}
"""``EnvConfig`` overrides of the KTH step (as ``evaluate --max-decisions 6000 --max-points 32768``)."""
COMMITTED_RULES: dict[str, Any] = {
    "blacklist_radius_m": None,
    "blacklist_retry": False,
    "blacklist_block_m": None,
}
"""``EnvConfig`` overrides of the five evaluation steps: the failed-goal rule their committed results were
measured with (a stuck or unreachable goal blacklists its whole frontier group, for good; as
``evaluate --env blacklist_radius_m=null --env blacklist_retry=false --env blacklist_block_m=null``). The
library's default blacklists only the cells near the goal and retries them (``docs/real_maps.md``); on
the paper's maps the two differ only in the episodes where a decision got stuck."""
STEPS: tuple[str, ...] = (
    "houseexpo4",
    "houseexpo_test37",
    "scalability_maps",
    "scalability_kth",
    "dungeon_test",
    "real_buildings",
    "scalability_timing",
)
"""The steps :func:`reproduce` can be limited to (``steps``); an evaluation step brings its oracle."""
CLASSIC_POLICIES: tuple[str, ...] = ("greedy", "tour", "dtour", "ctour", "stour", "cost", "random")
PRIVILEGED_POLICIES: tuple[str, ...] = ("ptour",)
"""Policies that read the true map (teachers / references, like the oracle): never in the comparison."""
SCALABILITY_POLICIES: tuple[str, ...] = ("dgcnn", "greedy", "cost", "tour", "dtour", "ctour", "stour")
"""The policies of the scalability steps (paper Sec. V-C: the learned policy against greedy and cost)."""


@dataclass(frozen=True)
class MapSets:
    """The map specifications of each evaluation step (anything :func:`frontier4d.maps.load_map` takes)."""

    houseexpo4: tuple[str, ...]
    test37: tuple[str, ...]
    scalability: tuple[str, ...]
    kth: tuple[str, ...] = ()
    dungeon: tuple[str, ...] = ()
    real: tuple[str, ...] = ()
    """The real-buildings step's maps (:func:`frontier4d.evaluation.real_buildings.real_building_maps`)."""


@dataclass(frozen=True)
class Plan:
    """Trials and sizes of a reproduce run (:func:`full_plan` / :func:`quick_plan`)."""

    trials_houseexpo4: int
    trials_test37: int
    trials_scalability: int
    trials_kth: int
    timing_sizes: tuple[int, ...]
    timing_episodes: int
    timing_decisions: int
    seed: int = 0
    trace_trials: int = 1
    trials_dungeon: int = 3
    maps_per_step: int | None = None
    """Run only the first this many maps of each step's set (None: all of them)."""
    max_decisions: int | None = None
    """Cap every evaluation's ``EnvConfig.max_decisions`` at this (None: the step's own limit)."""
    trials_real: int = 4
    """Trials per map of the real-buildings step."""


def full_plan() -> Plan:
    return Plan(100, 10, 10, 3, (256, 512, 1024, 2048), 2, 5)


def quick_plan() -> Plan:
    """A check that every step runs (each step's first map, one trial, episodes cut at 30 decisions):
    a few minutes on two cores. Its numbers are not the results."""
    return Plan(
        1, 1, 1, 1, (64, 128), 1, 2, trials_dungeon=1, maps_per_step=1, max_decisions=30, trials_real=1
    )


def default_map_sets(data: Path | None = None) -> MapSets:
    """The committed results' map sets, from the data folder (:func:`frontier4d.maps.data_dir`).

    Raises:
        MapError: one message naming what is missing when the data folder or one of its maps is absent.
    """
    if data is None:
        data = data_dir()
    if data is None or not Path(data).is_dir():
        raise MapError(
            "frontier4d reproduce needs the map data folder (houseexpo/, kth_mapex/, dungeon_maps/); none "
            "was found: set FRONTIER4D_DATA to it, or pass --maps-override for other maps"
        )
    data = Path(data)
    png = data / "houseexpo" / "png_100ppm"
    index = data / "houseexpo" / "index.csv"
    dungeon = data / "dungeon_maps" / "test"
    missing = [p for p in (png, index, data / "kth_mapex", dungeon) if not p.exists()]
    if missing:
        raise MapError(f"the data folder {data} lacks {', '.join(str(m) for m in missing)}")
    with open(index, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows or "in_map_id_test" not in rows[0]:
        raise MapError(f"{index}: no in_map_id_test split column")
    test = sorted(
        str(data / "houseexpo" / r["file"])
        for r in rows
        if r["format"] == "png_100ppm" and r["in_map_id_test"] == "1"
    )
    sets = MapSets(
        houseexpo4=tuple(str(png / f"{i}.png") for i in HOUSEEXPO4),
        test37=tuple(test),
        scalability=tuple(str(png / f"{i}.png") for i in SCALABILITY_HOUSEEXPO),
        kth=tuple(str(data / "kth_mapex" / k) for k in SCALABILITY_KTH),
        dungeon=tuple(str(dungeon / f"{n}.png") for n in DUNGEON_TEST),
        real=real_building_maps(data),
    )
    every = (*sets.houseexpo4, *sets.test37, *sets.scalability, *sets.kth, *sets.dungeon)
    absent = [s for s in every if not Path(s).exists()]
    if absent:
        raise MapError(f"the data folder {data} lacks {len(absent)} map(s), e.g. {absent[0]}")
    return sets


def available_policies_for_results() -> tuple[list[str], dict[str, str]]:
    """(policies to run, {skipped policy: why}): every registered policy that can be built without
    arguments; a learned one whose weights are not shipped raises CheckpointError and is skipped with
    that message. Learned policies come first, then greedy, tour, dtour, ctour, stour, cost, random.
    Privileged policies (:data:`PRIVILEGED_POLICIES`) are skipped: they are not fair competitors."""

    learned: list[str] = []
    skipped: dict[str, str] = {}
    for p in available_policies():
        if p in CLASSIC_POLICIES:
            continue
        if p in PRIVILEGED_POLICIES:
            skipped[p] = f"{p} reads the true map (a privileged reference); run it with --policies {p}"
            continue
        try:
            make_policy(p)
        except CheckpointError as exc:
            skipped[p] = str(exc)
            continue
        learned.append(p)
    return learned + [p for p in CLASSIC_POLICIES if p in available_policies()], skipped


@dataclass
class Report:
    """What a reproduce run did (written to ``OUT/reproduce.json``)."""

    quick: bool
    plan: dict[str, Any]
    policies: list[str]
    skipped_policies: dict[str, str]
    steps: list[dict[str, Any]] = field(default_factory=list)


def _log(msg: str, progress: bool) -> None:
    if progress:
        print(f"reproduce: {msg}", file=sys.stderr, flush=True)


def reproduce(
    out_dir: str | Path,
    *,
    quick: bool = False,
    map_sets: MapSets | None = None,
    policies: Sequence[str] | None = None,
    workers: int = 1,
    progress: bool = True,
    plan: Plan | None = None,
    ray_address: str | None = None,
    log: Callable[[str, bool], None] = _log,
    steps: Sequence[str] | None = None,
) -> Report:
    """Run every step of the module docstring into ``out_dir`` (resumable); returns what was done.

    Args:
        out_dir: the results folder (``docs/results`` for the committed results).
        quick: few trials and small timing sizes (a check, not the results).
        map_sets: the maps of each step (default :func:`default_map_sets`, which needs the data folder).
        policies: override the policy list (default :func:`available_policies_for_results`).
        workers: worker processes for the evaluations and the oracle.
        plan: override trials / sizes (default :func:`full_plan` or :func:`quick_plan`).
        ray_address: run the evaluation steps' episodes on ``workers`` Ray actors (see
            :func:`frontier4d.evaluation.evaluate`); the oracle and the timing steps stay on this machine.
        steps: run only these steps (:data:`STEPS`: an evaluation's name runs it and its oracle,
            ``"real_buildings"`` every sensor of it); None = all of them.
    """

    # every argument is checked before the output folder is made or any progress is printed
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if steps is not None:
        unknown = [s for s in steps if s not in STEPS]
        if unknown or isinstance(steps, str):
            raise ConfigError(
                f"unknown reproduce step {(unknown or [steps])[0]!r}; choose from {', '.join(STEPS)}"
            )
    wanted = set(STEPS if steps is None else steps)
    if policies is None:
        pols, skipped = available_policies_for_results()
    else:
        pols, skipped = _checked_policies(policies), {}
    if ray_address is not None:  # a missing extra or a bad address fails before any step runs
        ray_address = checked_address(ray_address)
    if map_sets is not None:
        _check_map_sets(map_sets)
    sets = map_sets if map_sets is not None else default_map_sets()
    plan = plan or (quick_plan() if quick else full_plan())
    cloud_pols = ("greedy", "dgcnn", "tour", "dtour", "ctour", "stour")  # the frontier-cloud policies
    timing_pols = [p for p in pols if p in cloud_pols] or pols[:1]
    if "scalability_timing" not in wanted:
        timing_pols = []
    for p in timing_pols:  # a timing folder of other settings is refused now, not after the evaluations
        check_resume(
            Path(out_dir) / "scalability_timing",
            p,
            episodes=plan.timing_episodes,
            decisions=plan.timing_decisions,
            seed=plan.seed,
        )
    for name, why in skipped.items():
        log(f"skipping policy {name}: {why}", progress)
    out = output_folder(out_dir, "results folder")
    report = Report(quick=quick, plan=asdict(plan), policies=pols, skipped_policies=skipped)

    def step(name: str, fn: Callable[[], Any], **info: Any) -> None:
        t0 = time.perf_counter()
        log(f"{name} ...", progress)
        fn()
        report.steps.append(
            {"step": name, "folder": str(out / name), "wall_s": round(time.perf_counter() - t0, 1), **info}
        )
        _write_report(out, report)

    large = [p for p in pols if p in SCALABILITY_POLICIES]
    base = dataclasses.replace(EnvConfig(), **COMMITTED_RULES)
    kth_env = dataclasses.replace(base, **KTH_ENV_LIMITS)
    evals = (
        ("houseexpo4", sets.houseexpo4, plan.trials_houseexpo4, pols, base),
        ("houseexpo_test37", sets.test37, plan.trials_test37, pols, base),
        ("scalability_maps", sets.scalability, plan.trials_scalability, large, base),
        ("scalability_kth", sets.kth, plan.trials_kth, large, kth_env),
        ("dungeon_test", sets.dungeon, plan.trials_dungeon, large, base),
    )
    real_pols = [p for p in pols if p in REAL_POLICIES]
    sensors = REAL_SENSORS[:1] if plan.maps_per_step is not None else REAL_SENSORS
    evals += tuple(
        (f"real_buildings/{sensor}", sets.real, plan.trials_real, real_pols, sensor_env(fov, rng))
        for sensor, fov, rng in sensors
    )
    evals = tuple(e for e in evals if e[0].split("/")[0] in wanted)
    if plan.maps_per_step is not None or plan.max_decisions is not None:
        evals = tuple(
            (name, maps[: plan.maps_per_step], trials, step_pols, _capped(env_cfg, plan.max_decisions))
            for name, maps, trials, step_pols, env_cfg in evals
        )
    for name, maps, trials, step_pols, env_cfg in evals:
        if not maps or not step_pols:
            log(f"{name}: nothing to run (no maps or policies)", progress)
            continue

        def run_eval(name=name, maps=maps, trials=trials, step_pols=step_pols, env_cfg=env_cfg) -> None:
            d = evaluate(
                list(maps),
                step_pols,
                trials,
                plan.seed,
                workers=workers,
                out_dir=out / name,
                env_config=env_cfg,
                progress=progress,
                trace_trials=plan.trace_trials,
                ray_address=ray_address,
            )
            summarize(d)
            make_figures(d)

        step(name, run_eval, maps=len(maps), trials=trials, policies=step_pols)
    for name, maps, trials, _, env_cfg in evals:
        if not maps or not (out / name / "episodes.csv").exists():
            continue

        def run_orc(name=name, maps=maps, trials=trials, env_cfg=env_cfg) -> None:
            d = run_oracle(
                list(maps),
                trials,
                plan.seed,
                workers=workers,
                out_dir=out / f"oracle_{name}",
                sim_config=env_cfg.sim,
                progress=progress,
            )
            ratio_table(out / name, d)

        step(f"oracle_{name}", run_orc, maps=len(maps), trials=trials)
    for p in timing_pols:
        step(
            "scalability_timing",
            lambda p=p: scalability_study(
                plan.timing_sizes,
                p,
                out / "scalability_timing",
                episodes=plan.timing_episodes,
                decisions=plan.timing_decisions,
                seed=plan.seed,
                progress=progress,
            ),
            policy=p,
            sizes=list(plan.timing_sizes),
        )
    return report


def _capped(env_cfg: EnvConfig, max_decisions: int | None) -> EnvConfig:
    if max_decisions is None or env_cfg.max_decisions <= max_decisions:
        return env_cfg
    return dataclasses.replace(env_cfg, max_decisions=max_decisions)


def _checked_policies(policies: Sequence[str]) -> list[str]:
    """The given policy names (:func:`~frontier4d.evaluation.jobs.policy_names`: stripped, empty ones dropped,
    duplicates once); ConfigError when none is left or one cannot be built (unknown name, learned policy
    without weights)."""
    pols = policy_names(policies)
    for p in pols:
        make_policy(p)
    return pols


def _check_map_sets(sets: MapSets) -> None:
    """Load every map of ``sets`` once, as the evaluation steps will: a missing or malformed map (or two
    of one name in a step) is one MapError before anything is written."""

    backend = Backend()
    for f in dataclasses.fields(sets):
        maps = getattr(sets, f.name)
        if maps:
            load_maps(list(maps), EnvConfig(), backend)


def _write_report(out: Path, report: Report) -> None:

    data = {**asdict(report), "git_revision": git_commit()}
    (out / "reproduce.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
