"""Teach the frontier Q-network the ``tour`` teacher's choices with DAgger (Ross et al. 2011).

Double DQN on a CPU learns little more than greedy in the hours it has (issue 5: 1.01-1.02x greedy's
path). The tour teacher (:mod:`frontier4d.planning.tours`) explores about 0.9x greedy's path on the train
maps, so the net is taught to copy it instead:

* **Data.** Iteration ``i`` rolls ``episodes_per_iter`` episodes on the train maps. At every decision the
  state is stored as the net sees it (the compact, voxel-down-sampled cloud) with the teacher's choice as
  its label: the compact frontier row of the teacher's cell (or the one nearest to it when voxel
  down-sampling dropped that cell). The episode follows the teacher with probability
  ``beta_i = beta0 * beta_decay^i`` at every decision and the net otherwise, so later iterations label
  the states the net itself reaches (DAgger), not only the teacher's.
* **Loss.** Cross-entropy of the softmax over each cloud's frontier Q-values against the label, over the
  whole aggregated dataset, ``epochs`` passes per iteration with Adam. The output stays one score per
  frontier point and the policy is still ``argmax_f Q(X_t, f)``, so the result loads and runs as the
  ``dgcnn`` policy; the scores are then logits of the teacher's choice rather than returns.
  ``soft_tau_m > 0`` replaces the one-hot label by a distribution over all the tour's stops.
* **Teacher.** The tour of ``ImitateConfig.tour``; with ``hidden_min_cells > 0`` it is the privileged
  ``ptour``, which skips the frontier groups that hide no free space in the true map. The student never
  sees the true map: it learns to guess, from the shape of its own observation, what the teacher knows.
* **Input.** ``group_feature`` trains a net that also reads each point's frontier-group size (a fifth
  channel, ``NetConfig.group_feature``); without it the net cannot tell a sliver from an opening, which
  is most of what the teacher's choice depends on. The shipped weights are such a net.
* **Run folder** (``--out RUN``): ``config.json``, ``metrics.jsonl`` (per iteration: samples, episode
  paths, the net's agreement with the teacher on the iteration's new states before it trains on them,
  loss, times), ``dataset.npz`` (every labelled state), ``dgcnn.safetensors`` (+ ``.json`` sidecar) and
  ``optimizer.pt`` after each iteration (staged in ``next_iteration/`` and committed by ``progress.json``,
  so a run killed at any point resumes as if it had not been), and ``learning_curve.png``
  (:func:`frontier4d.viz.training.plot_imitation_curve`). ``resume`` continues after the last finished
  iteration; with ``iterations=N`` (``--resume --set iterations=N``) it extends a finished run.

Every random choice comes from ``seed``: episode ``e`` of iteration ``i`` resets with
``SeedSequence([seed, 2, i, e])`` and draws its mixture coin from the same number; the dataset's
shuffling and torch's generator of iteration ``i`` have their own streams
(:func:`frontier4d.learning.dagger.episode_seed`).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.config import EnvConfig, check_int
from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.evaluation import ray_pool
from frontier4d.learning.dagger import (
    DAGGER_SHUFFLE,
    DAGGER_TORCH,
    Dataset,
    ImitateConfig,
    episode_seed,
    iteration_line,
    load_init_dataset,
    ray_rollout_pool,
    roll_episode,
    rollouts_on_ray,
    run_record,
    train_epochs,
    worker_roll,
)
from frontier4d.nets import FrontierQNet, TourChannel
from frontier4d.nets.weights import load_policy_weights, save_policy_weights
from frontier4d.planning.tours import TourConfig
from frontier4d.policies.dgcnn import channel_tour_config, channel_tour_name
from frontier4d.runs import CONFIG_JSON, RunFolder, atomic_write_text, file_problem
from frontier4d.viz.training import plot_imitation_curve


def with_input_channels(
    net: FrontierQNet, group_feature: bool = False, tour_feature: bool = False, tour_prior: float = 0.0
) -> FrontierQNet:
    """A copy of ``net`` that also reads the group channel (``NetConfig.group_feature``) and/or the tour
    channel (``NetConfig.tour_channel``, of the ``dtour`` tour when new) when asked: the first EdgeConv
    gains an input column of zero weight for each new channel, at its place in the column order, and a
    new tour channel's skip weight starts at ``tour_prior`` (``TourChannel.prior``). With
    ``tour_prior = 0`` the copy acts exactly as
    ``net`` does. A net that already reads what is asked is returned as is (a flag left False never
    removes a channel)."""
    cfg = net.config
    new_tour = tour_feature and not cfg.tour_feature
    want = replace(
        cfg,
        group_feature=cfg.group_feature or group_feature,
        tour_channel=TourChannel(prior=float(tour_prior)) if new_tour else cfg.tour_channel,
    )
    if want == cfg:
        return net
    wide = FrontierQNet(want)
    state = {k: v.clone() for k, v in net.state_dict().items()}
    w = state["edge_convs.0.lin.weight"]  # [out, 2 * C]: [W1 (x_i) | W2 (x_j - x_i)]
    c = cfg.in_channels
    zero = torch.zeros((w.shape[0], 1), dtype=w.dtype)

    def widen(half: torch.Tensor) -> torch.Tensor:
        cols = [half[:, :4]]
        at = 4
        for old, new in ((cfg.group_feature, want.group_feature), (cfg.tour_feature, want.tour_feature)):
            if old:
                cols.append(half[:, at : at + 1])
                at += 1
            elif new:
                cols.append(zero)
        return torch.cat(cols, dim=1)

    state["edge_convs.0.lin.weight"] = torch.cat([widen(w[:, :c]), widen(w[:, c:])], dim=1)
    if new_tour:
        state["tour_weight"] = torch.tensor(float(tour_prior), dtype=w.dtype)
    wide.load_state_dict(state)
    wide.eval()
    return wide


def with_group_channel(net: FrontierQNet) -> FrontierQNet:
    """:func:`with_input_channels` with the group channel."""
    return with_input_channels(net, group_feature=True)


def _start_net(weights: str | Path, config: ImitateConfig) -> FrontierQNet:
    """The net a run starts (or resumes) from: ``weights``, widened to the channels ``config`` asks, and
    marked with the dead-end mask (``NetConfig.action_mask``) and the channel's tour
    (``TourChannel.tour``: the tour of ``config.tour_commit_m`` / ``tour_split_m`` where they are > 0, the
    initial weights' own commitment and split where they are 0) when ``config`` asks."""
    net = load_policy_weights(weights)
    net = with_input_channels(net, config.group_feature, config.tour_feature, config.tour_prior)
    marks = {}
    if config.dead_ends and not net.config.masks_dead_ends:
        marks["action_mask"] = "dead_ends"
    for field in ("tour_commit_m", "tour_split_m"):
        if getattr(config, field) > 0 and not net.config.tour_feature:
            raise ConfigError(f"ImitateConfig.{field} needs the tour channel (tour_feature=true)")
    if net.config.tour_feature:
        own = channel_tour_config(net.config)
        commit = config.tour_commit_m if config.tour_commit_m > 0 else own.commit_m
        split = config.tour_split_m if config.tour_split_m > 0 else own.split_m
        tour = channel_tour_name(commit, split)
        if tour != net.config.tour_channel.tour:
            marks["tour_channel"] = replace(net.config.tour_channel, tour=tour)
    if marks:
        marked = FrontierQNet(replace(net.config, **marks))
        marked.load_state_dict(net.state_dict())
        net = marked.eval()
    return net


_STAGE_DIR = "next_iteration"
"""Where an iteration's weights, optimizer state, dataset and metrics record are written before
``progress.json`` commits them (see :func:`_commit_iteration`)."""
_STAGED_FILES = ("dgcnn.safetensors", "dgcnn.json", "optimizer.pt", "dataset.npz")


def _commit_iteration(
    out: Path, net: FrontierQNet, opt: torch.optim.Optimizer, ds: Dataset, rec: dict
) -> None:
    """Save iteration ``rec["iteration"]`` so that a kill at any point resumes as if it had not happened.

    Everything is first written to ``out/next_iteration/`` (the metrics record last); replacing
    ``progress.json`` is the commit; then the files are moved into place and the record written to
    ``metrics.jsonl`` (:func:`_finish_commit`, which a resume repeats). Until the commit, ``out`` holds
    the previous iteration's state untouched, which is what a resumed run starts this iteration from."""
    stage = out / _STAGE_DIR
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    save_policy_weights(net, stage / "dgcnn.safetensors")
    torch.save(opt.state_dict(), stage / "optimizer.pt")
    ds.save(stage / "dataset.npz")
    atomic_write_text(stage / "record.json", json.dumps(rec))
    atomic_write_text(out / "progress.json", json.dumps({"iterations_done": int(rec["iteration"]) + 1}))
    _finish_commit(out)


def iterations_done(out: Path) -> int:
    """The finished iterations ``out/progress.json`` records (0 without one); CheckpointError naming the
    file when it is damaged."""
    progress = out / "progress.json"
    if not progress.is_file():
        return 0
    try:
        data = json.loads(progress.read_text())
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        done = data["iterations_done"]
        if not isinstance(done, int) or isinstance(done, bool) or done < 0:
            raise ValueError(f"iterations_done is {done!r}, expected a count")
        return done
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = "no key 'iterations_done'" if isinstance(exc, KeyError) else file_problem(progress, exc)
        raise CheckpointError(
            f'--resume: {progress} is damaged ({why}); write {{"iterations_done": N}} into it, N = the '
            f"iterations {out / 'metrics.jsonl'} records (one line each), or start a new run in another --out"
        ) from exc


def _read_run_config(out: Path) -> tuple[dict, ImitateConfig]:
    """``config.json`` of an imitation run for ``resume`` and its config; CheckpointError naming it."""
    want = {"config": dict, "seed": int, "maps": list, "init_weights": str}
    meta = RunFolder(out).read_resume_record(CONFIG_JSON, "an imitation run", want, kind="imitate")
    if not all(isinstance(m, str) for m in meta["maps"]):
        raise CheckpointError(
            f"--resume: {out / CONFIG_JSON} is not an imitation run config (bad or missing maps)"
        )
    try:
        config = ImitateConfig(**meta["config"]).validate()
    except (TypeError, ConfigError) as exc:
        raise CheckpointError(f"--resume: {out / CONFIG_JSON} holds a bad imitation config ({exc})") from exc
    return meta, config


def _resume_part(out: Path, name: str, read: Callable[[Path], Any]) -> Any:
    """``read(out / name)`` of a file a resumed run needs; any failure (missing, empty, torn, foreign: the
    file readers raise many error types) is one CheckpointError naming the file and what to do."""
    try:
        return read(out / name)
    except ConfigError:  # the run's config does not fit its files: that error says so
        raise
    except Exception as exc:  # torch, numpy and safetensors raise their own error types
        keep = [f"--init-weights {out / 'dgcnn.safetensors'}"] if name != "dgcnn.safetensors" else []
        if name != "dataset.npz":
            keep.append(f"--set init_dataset={out / 'dataset.npz'}")
        why = file_problem(out / name, exc)
        raise CheckpointError(
            f"--resume: {out / name} is damaged ({why}): the run cannot be resumed; start a new run in "
            f"another --out (with {' and '.join(keep)} to keep what it learnt)"
        ) from exc


def _load_run_dataset(path: Path, net: FrontierQNet) -> Dataset:
    """A resumed run's ``dataset.npz``, checked to be consistent and of the net's input channels."""
    ds = Dataset.load(path)
    n = len(ds.labels)
    if not len(ds.points) == len(ds.n_frontier) == len(ds.soft) == len(ds.allowed) == n:
        raise ValueError("its arrays do not agree in length")
    want = net.config.in_channels
    for p, nf, lab, allowed in zip(ds.points, ds.n_frontier, ds.labels, ds.allowed, strict=True):
        if p.ndim != 2 or p.shape[1] != want:
            raise ValueError(f"it holds clouds of shape {p.shape}, the net reads {want} columns")
        if not 0 <= lab < nf <= len(p) or len(allowed) != nf:
            raise ValueError("its labels do not fit its clouds")
    return ds


def _finish_commit(out: Path) -> None:
    """Put a staged iteration in place if ``progress.json`` committed it, else drop it (idempotent)."""
    stage = out / _STAGE_DIR
    if not stage.is_dir():
        return
    done = iterations_done(out)
    record = stage / "record.json"
    rec = None
    if record.is_file():
        try:
            rec = json.loads(record.read_text())
            if not isinstance(rec, dict) or not isinstance(rec.get("iteration"), int):
                raise ValueError("not a metrics record of an iteration")
        except (OSError, ValueError) as exc:
            raise CheckpointError(
                f"--resume: {record} (the iteration being saved when the run stopped) is damaged "
                f"({file_problem(record, exc)}); delete the folder {stage} and resume again"
            ) from exc
    if rec is not None and int(rec["iteration"]) == done - 1:
        for name in _STAGED_FILES:
            if (stage / name).exists():
                os.replace(stage / name, out / name)
        metrics = out / "metrics.jsonl"
        lines = metrics.read_text().splitlines() if metrics.is_file() else []
        kept = []
        for line in lines:  # earlier iterations' records (a torn or repeated line is dropped)
            try:
                if int(json.loads(line)["iteration"]) < int(rec["iteration"]):
                    kept.append(line + "\n")
            except (ValueError, KeyError, TypeError):
                continue
        atomic_write_text(metrics, "".join(kept) + json.dumps(rec) + "\n")
    shutil.rmtree(stage)


def imitate(
    out: str | Path,
    maps: list[str],
    init_weights: str | Path,
    config: ImitateConfig | None = None,
    seed: int = 0,
    resume: bool = False,
    env_config: EnvConfig | None = None,
    log: Callable[[str], None] = print,
    iterations: int | None = None,
    workers: int | None = None,
    ray_address: str | None = None,
) -> Path:
    """Run (or resume) DAgger into ``out``; returns the path of the trained ``dgcnn.safetensors``.

    ``iterations`` (with ``resume``) extends or shortens the recorded total: a finished run continues
    with iteration ``done``, beta following the same schedule; ``config.json`` records the new total.

    ``workers`` (default ``config.workers``) and ``ray_address`` choose where the episodes are rolled,
    not what they are (each episode has its own seed, and the results are gathered in order), so they
    may change on ``resume``: ``ray_address`` rolls them on that many Ray actors (the optional ``ray``
    extra; ``"local"``, ``"auto"``, ``"HOST:PORT"``, see :mod:`frontier4d.evaluation.ray_pool`). The parent
    loads the maps once and sends them, and sends each iteration's weights, so the other machines need
    frontier4d, not the map data. Training stays in this process."""
    if workers is not None:
        check_int("workers", workers, 1)

    # on Ray, connected before anything is written (an unreachable cluster leaves no files); the CPUs
    # are those of a "local" instance
    with ray_pool.session(ray_address, workers or os.cpu_count() or 1):
        return _imitate(
            out,
            maps=maps,
            init_weights=init_weights,
            config=config,
            seed=seed,
            resume=resume,
            env_config=env_config,
            log=log,
            iterations=iterations,
            workers=workers,
            on_ray=ray_address is not None,
        )


def _imitate(
    out: str | Path,
    *,
    maps: list[str],
    init_weights: str | Path,
    config: ImitateConfig | None,
    seed: int,
    resume: bool,
    env_config: EnvConfig | None,
    log: Callable[[str], None],
    iterations: int | None,
    workers: int | None,
    on_ray: bool = False,
) -> Path:
    """:func:`imitate` (inside a Ray session when ``on_ray``)."""
    out = Path(out)
    folder = RunFolder(out, "imitation run folder")
    if iterations is not None and not resume:
        raise ConfigError("iterations= extends a resumed run; a new run takes config.iterations")
    if resume:
        meta, config = _read_run_config(out)
        seed, maps = int(meta["seed"]), list(meta["maps"])
        if iterations is not None and int(iterations) != config.iterations:
            config = replace(config, iterations=int(iterations)).validate()
            meta["config"] = asdict(config)
            folder.write_record(CONFIG_JSON, meta, newline=False)
    else:
        config = (config or ImitateConfig()).validate()
        folder.check_new(CONFIG_JSON, "pass --resume or another --out")
        if not maps:
            raise ConfigError("imitation needs at least one training map")
        net = _start_net(init_weights, config)  # a bad checkpoint fails before the folder exists
        if config.init_dataset:  # so does a bad init dataset
            init_ds = load_init_dataset(Path(config.init_dataset), net)

        folder.create()  # a path that cannot be a folder is one clear error
        record = run_record("imitate", config, seed, maps, init_weights)
        folder.write_record(CONFIG_JSON, record, newline=False)
    if resume:  # an iteration killed while its files were put in place: finish (or drop) it
        _finish_commit(out)
    tour = TourConfig(**config.tour)
    env_config = env_config or config.env_config()
    weights = out / "dgcnn.safetensors"
    done = iterations_done(out)
    if resume:
        if done:
            net = _resume_part(out, weights.name, lambda p: _start_net(p, config))
        else:
            net = _start_net(meta["init_weights"], config)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    ds = Dataset()
    if not done and config.init_dataset:
        ds = init_ds if not resume else load_init_dataset(Path(config.init_dataset), net)
    if done:
        ds = _resume_part(out, "dataset.npz", lambda p: _load_run_dataset(p, net))
        _resume_part(out, "optimizer.pt", lambda p: opt.load_state_dict(torch.load(p, weights_only=True)))
    else:
        save_policy_weights(net, out / "init.safetensors")
    n_workers = workers if workers is not None else config.workers
    pool = ray_rollout_pool(maps, env_config, n_workers) if on_ray else None
    try:
        for it in range(done, config.iterations):
            t0 = time.perf_counter()
            beta = config.beta0 * config.beta_decay**it
            src = out / ("init.safetensors" if it == 0 else "dgcnn.safetensors")
            jobs = [
                (
                    maps,
                    env_config,
                    src,
                    tour,
                    beta,
                    episode_seed(seed, it, e),
                    config.max_decisions,
                    config.soft_tau_m,
                )
                for e in range(config.episodes_per_iter)
            ]
            if pool is not None:
                eps = rollouts_on_ray(pool, jobs, src)
            elif n_workers > 1:
                import multiprocessing as mp

                with mp.get_context("spawn").Pool(n_workers) as mp_pool:
                    eps = mp_pool.map(worker_roll, jobs, chunksize=1)
            else:
                eps = [roll_episode(maps, env_config, net, tour, beta, j[5], j[6], j[7]) for j in jobs]
            t_roll = time.perf_counter() - t0
            hits = [s == lab for ep in eps for s, lab in zip(ep.student, ep.labels, strict=True)]
            agree = float(np.mean(hits)) if hits else None
            for ep in eps:
                ds.add(ep)
            rng = np.random.default_rng(episode_seed(seed, it, 0, DAGGER_SHUFFLE))
            torch.manual_seed(episode_seed(seed, it, 0, DAGGER_TORCH))
            loss = train_epochs(net, opt, ds, config, rng)
            rec = {
                "iteration": it,
                "beta": beta,
                "samples": len(ds),
                "new_samples": sum(len(e.labels) for e in eps),
                "agreement_before": agree,
                "loss": loss,
                "episode_path_at_goal_m": [e.path_at_goal_m for e in eps],
                "episode_explored": [e.explored for e in eps],
                "rollout_s": t_roll,
                "total_s": time.perf_counter() - t0,
            }
            _commit_iteration(out, net, opt, ds, rec)

            plot_imitation_curve(out / "metrics.jsonl", out / "learning_curve.png")
            goal = [e.path_at_goal_m for e in eps if e.path_at_goal_m is not None]
            log(iteration_line(it, beta, len(ds), agree, loss, goal, len(eps), "path", rec["total_s"]))
    finally:
        if pool is not None:
            pool.close()
    return weights
