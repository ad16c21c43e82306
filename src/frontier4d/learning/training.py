"""The double-DQN training loop (:func:`train`): run folder, reward shaping, teacher demonstrations and
pretraining, episodes, logging and resume (the learner itself is :mod:`frontier4d.learning.dqn`).

Episode ``e`` is reset with the seed ``SeedSequence([seed, 0, e])`` (:func:`episode_seed`), so a resumed run
continues exactly."""

from __future__ import annotations

import dataclasses
import math
import os
import random
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d import interrupt
from frontier4d.errors import CheckpointError, ConfigError, Frontier4DWarning
from frontier4d.evaluation.seeding import derived_seed
from frontier4d.learning.checkpoints import TrainState, load_checkpoint, save_checkpoint
from frontier4d.learning.dqn import DQNConfig, DQNLearner, NStepAccumulator, linear_epsilon
from frontier4d.nets import (
    NET_CONFIGS,
    NetConfig,
)
from frontier4d.nets.weights import resolve_device
from frontier4d.runs import CONFIG_JSON, RunFolder, git_revision
from frontier4d.viz.training import plot_learning_curve

TRAIN_EPISODES, DEMO_EPISODES = 0, 1
"""The streams of :func:`episode_seed`: online episodes, teacher demonstration episodes."""


def episode_seed(seed: int, episode: int, stream: int = TRAIN_EPISODES) -> int:
    """The reset seed of episode ``episode`` (>= 0) of a run with seed ``seed``:
    ``SeedSequence([seed, stream, episode])`` (:func:`~frontier4d.evaluation.seeding.derived_seed`)."""
    return derived_seed(seed, stream, episode)


def shaped_reward(reward: float, prev_info: dict, info: dict, cfg: DQNConfig) -> float:
    """The reward the learner stores (the environment's reward is logged unchanged).

    ``env_reward_weight * r_env - path_reward_per_m * (metres travelled during the decision)
    + explored_reward * (explored-ratio gain during the decision)``, the differences taken between the
    ``info`` dicts before and after the step. With the defaults (1, 0, 0) it is the paper's Eq. 4-5
    reward. Why a path term: the evaluation metric is the path length until 95 % is explored, and the
    episode terminates there, so with ``env_reward_weight=0`` the undiscounted return is
    ``explored_reward * (0.95 - start ratio) - path_reward_per_m * (path to 95 %)``: a constant minus
    the metric. The explored term is ``Phi(s') - Phi(s)`` with ``Phi = explored_reward * ratio``, a
    potential-based shaping (exact for gamma = 1) that gives dense credit without moving the optimum.
    """
    if cfg.env_reward_weight == 1.0 and cfg.path_reward_per_m == 0.0 and cfg.explored_reward == 0.0:
        return float(reward)
    out = cfg.env_reward_weight * float(reward)
    if cfg.path_reward_per_m:
        out -= cfg.path_reward_per_m * (
            float(info.get("path_length_m") or 0.0) - float(prev_info.get("path_length_m") or 0.0)
        )
    if cfg.explored_reward:
        out += cfg.explored_reward * (
            float(info.get("explored_ratio") or 0.0) - float(prev_info.get("explored_ratio") or 0.0)
        )
    return out


def collect_demonstrations(
    learner: DQNLearner,
    env: Any,
    config: DQNConfig,
    seed: int,
    state: TrainState,
    log: Callable[[dict], None],
) -> None:
    """Fill ``learner.demos`` with ``config.pretrain_demos`` transitions of the greedy nearest-frontier
    teacher (``learner.teacher``), n-step and reward-shaped like the online transitions. Demonstration
    episodes use their own seeds (``episode_seed(seed, i, DEMO_EPISODES)``), never an online episode's."""
    if learner.demos is None:
        learner.demos = learner.build_demo_buffer(config.pretrain_demos)
    nstep = NStepAccumulator(config.n_step, config.gamma)
    ep = 0
    while state.demo_steps < config.pretrain_demos:
        obs, info = env.reset(seed=episode_seed(seed, ep, DEMO_EPISODES))
        cloud = learner.encode(obs, env)
        n, ret, t0 = 0, 0.0, time.perf_counter()
        while learner.n_actions(cloud) > 0:
            a = learner.teacher(cloud)
            prev = info
            obs, reward, term, trunc, info = env.step(learner.env_action(cloud, a))
            next_cloud = learner.encode(obs, env)
            state.demo_steps += 1
            n += 1
            ret += float(reward)
            r = shaped_reward(reward, prev, info, config)
            over = (
                term
                or trunc
                or learner.n_actions(next_cloud) == 0
                or state.demo_steps >= config.pretrain_demos
            )
            for c, act_i, g, nc, te, disc in nstep.push(cloud, a, r, next_cloud, bool(term), over):
                learner.store(c, act_i, g, nc, te, disc, demo=True)
            if over:
                break
            cloud = next_cloud
        log(
            {
                "kind": "demo_episode",
                "episode": ep,
                "demo_steps": state.demo_steps,
                "decisions": n,
                "return": ret,
                "steps_per_s": n / max(time.perf_counter() - t0, 1e-9),
                **{k: _num(info.get(k)) for k in ("explored_ratio", "path_length_m")},
            }
        )
        ep += 1


def pretrain(learner: DQNLearner, config: DQNConfig, log: Callable[[dict], None]) -> None:
    """DQfD pretraining: ``pretrain_updates`` batched updates on demonstrations only, loss =
    TD (Eq. 7-8) + ``margin_weight * J_E``; the target net follows every ``pretrain_target_every``."""
    t0 = time.perf_counter()
    losses, margins = [], []
    for u in range(config.pretrain_updates):
        loss, _ = learner.update_once(config.batch_size, demos_only=True)
        losses.append(loss)
        if learner.last_margin_loss is not None:
            margins.append(learner.last_margin_loss)
        if (u + 1) % config.pretrain_target_every == 0:
            learner.sync_target()
        if (u + 1) % config.log_every == 0 or u + 1 == config.pretrain_updates:
            log(
                {
                    "kind": "pretrain",
                    "update": u + 1,
                    "loss": float(np.mean(losses)),
                    "margin_loss": float(np.mean(margins)) if margins else None,
                    "updates_per_s": (u + 1) / max(time.perf_counter() - t0, 1e-9),
                }
            )
            losses, margins = [], []
    learner.sync_target()


def train(
    env_factory: Callable[[], Any],
    out_dir: str | Path,
    *,
    net_config: NetConfig,
    config: DQNConfig,
    seed: int = 0,
    device: str = "cpu",
    resume: bool = False,
    run_info: dict | None = None,
    stop_at_step: int | None = None,
    progress: Callable[[dict], None] | None = None,
    learner_cls: type[DQNLearner] = DQNLearner,
    init_weights: str | Path | None = None,
) -> dict:
    """Train a double-DQN frontier policy on the environments ``env_factory()`` builds.

    ``out_dir`` receives ``config.json`` (resolved net / DQN config, seed, git revision, ``run_info``),
    ``metrics.jsonl`` (one JSON object per line, ``"kind": "train"`` every ``log_every`` steps and
    ``"kind": "episode"`` per episode), ``checkpoints/``, the final ``dgcnn.safetensors`` + ``.json`` and
    ``learning_curve.png``. ``resume=True`` continues from the latest checkpoint (the saved configuration
    is used; ``config.total_steps`` may extend it); a run killed before its first checkpoint starts again
    from step 0 under its saved configuration. ``stop_at_step`` ends the loop abruptly at that step,
    without a checkpoint (tests use it to simulate a killed run). ``learner_cls`` is a
    :class:`DQNLearner` subclass for another network / action set (its ``weights_file`` replaces
    ``dgcnn.safetensors``). ``init_weights`` (a new run only) starts the online and target networks from
    saved weights of the same architecture (e.g. the shipped policy), so training can continue when a run
    folder with its replay buffer is gone; the replay buffer then starts empty. Returns a summary dict.
    """
    if init_weights is not None and resume:
        raise ConfigError("init_weights starts a new run; it cannot be combined with resume")
    init_state = None
    if init_weights is not None:  # checked before anything is written, so a bad file leaves no run behind
        probe = learner_cls(net_config, config.validate(), seed=seed, device=resolve_device(device))
        loaded = probe.load_weights(init_weights)
        init_state = loaded.state_dict()
        try:
            probe.q.load_state_dict(init_state)
        except RuntimeError as exc:
            theirs, ours = getattr(loaded, "config", None), getattr(probe.q, "config", None)
            if dataclasses.is_dataclass(theirs) and type(theirs) is type(ours):
                diff = [
                    f"{f.name}={getattr(theirs, f.name)!r} (this run: {getattr(ours, f.name)!r})"
                    for f in dataclasses.fields(theirs)
                    if getattr(theirs, f.name) != getattr(ours, f.name)
                ]
                why = "their network differs: " + ", ".join(diff)
            else:
                why = str(exc).splitlines()[0]
            msg = f"{init_weights}: weights do not fit this run's network ({why})"
            raise CheckpointError(msg) from None
        theirs = getattr(getattr(loaded, "config", None), "tour_channel", None)
        ours = getattr(net_config, "tour_channel", None)
        if theirs is not None and ours is not None and theirs.tour != ours.tour:
            # same shapes, another tour channel: the start would read inputs it never saw
            presets = [
                n for n, c in NET_CONFIGS.items() if c.tour_channel and c.tour_channel.tour == theirs.tour
            ]
            fix = f" (--config {presets[0]} reads it)" if presets else ""
            raise CheckpointError(
                f"{init_weights}: their tour channel is another tour's ({theirs.tour}; this run: "
                f"{ours.tour}); start from them with the net config that matches{fix}"
            )
    run = Path(out_dir)
    folder = RunFolder(run, "run folder")
    restart = False
    if resume:
        saved = read_run_config(run)
        if saved.get("algo", "dgcnn") != learner_cls.algo:
            raise CheckpointError(
                f"--resume: {run} was trained with --algo {saved.get('algo', 'dgcnn')}, "
                f"not {learner_cls.algo}"
            )
        net_config = learner_cls.net_config_from_dict(saved["net_config"])
        config = dataclasses.replace(DQNConfig.from_dict(saved["dqn_config"]), total_steps=config.total_steps)
        seed = int(saved["seed"])
        if not (run / "checkpoints" / "latest.json").exists():
            if saved.get("init_weights"):  # its start weights are not in the run folder
                raise CheckpointError(
                    f"--resume: {run} has no checkpoint yet (no checkpoints/latest.json) and started from "
                    f"{saved['init_weights']}: delete the folder and start it again with --init-weights"
                )
            # killed before its first checkpoint: start it again from step 0 under its saved config (the
            # same seed gives the same run as one never killed)
            restart = True
    else:
        folder.check_new(CONFIG_JSON)
    env = env_factory()  # a bad map or env setting fails here, before a fresh run folder is written
    if not resume:
        folder.create()  # a path that cannot be a folder is one clear error
        meta = {
            "net_config": net_config.to_dict(),
            "dqn_config": dataclasses.asdict(config.validate()),
            "seed": seed,
            "device": device,
            "git_revision": git_revision(),
            "algo": learner_cls.algo,
            "init_weights": None if init_weights is None else str(init_weights),
            **(run_info or {}),
        }
        folder.write_record(CONFIG_JSON, meta, newline=False)
    config = config.validate()
    dev = resolve_device(device)
    prev = (torch.are_deterministic_algorithms_enabled(), torch.get_num_threads())
    if config.deterministic:
        torch.use_deterministic_algorithms(True)
        if dev.type == "cpu":
            torch.set_num_threads(1)
    try:
        return _train_loop(
            env,
            run,
            net_config,
            config,
            seed,
            dev,
            resume and not restart,
            stop_at_step,
            progress,
            learner_cls,
            init_state,
        )
    finally:
        torch.use_deterministic_algorithms(prev[0])
        torch.set_num_threads(prev[1])


_RUN_KEYS = ("net_config", "dqn_config", "seed")


def read_run_config(run: Path) -> dict:
    """``run/config.json`` of a training run for ``--resume``; CheckpointError naming what is wrong
    (:meth:`frontier4d.runs.RunFolder.read_resume_record`)."""
    saved = RunFolder(run).read_resume_record(CONFIG_JSON, "a training run", _RUN_KEYS)
    maps = saved.get("maps")
    if maps is not None and not (isinstance(maps, list) and all(isinstance(m, str) for m in maps)):
        raise CheckpointError(f"--resume: {run / CONFIG_JSON}: 'maps' must be a list of map specs")
    return saved


def resume_metrics(path: Path, offset: int) -> None:
    """Make ``path`` (a run's ``metrics.jsonl``) continue where a checkpoint recorded it ``offset`` bytes
    long: the lines written after the checkpoint are cut. It is never extended (``truncate`` past the end
    pads with NUL bytes): a file shorter than recorded (emptied or edited by hand) is kept as it is, with a
    Frontier4DWarning, and the resumed run appends to it from a line start."""
    size = path.stat().st_size if path.exists() else 0
    if size > offset:
        with open(path, "r+b") as fh:
            fh.truncate(offset)
    elif size < offset:
        what = "is missing" if not path.exists() else f"holds {size} bytes"
        warnings.warn(
            f"{path} {what}, less than the {offset} bytes the checkpoint recorded (lines were removed or "
            "the file replaced): the resumed run appends its lines to what is left",
            Frontier4DWarning,
            stacklevel=3,
        )
        if size:
            with open(path, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                torn = fh.read(1) != b"\n"
            if torn:  # a torn last line: the next record starts on a line of its own
                with open(path, "ab") as fh:
                    fh.write(b"\n")


def _train_loop(
    env: Any,
    run: Path,
    net_config: NetConfig,
    config: DQNConfig,
    seed: int,
    dev: torch.device,
    resume: bool,
    stop_at_step: int | None,
    progress: Callable[[dict], None] | None,
    learner_cls: type[DQNLearner] = DQNLearner,
    init_state: dict | None = None,
) -> dict:
    random.seed(seed)
    learner = learner_cls(net_config, config, seed=seed, device=dev)
    if init_state is not None:
        learner.q.load_state_dict(init_state)
        learner.target.load_state_dict(learner.q.state_dict())
    metrics_path = run / "metrics.jsonl"
    state = TrainState()
    if resume:
        state = load_checkpoint(run, learner)
        resume_metrics(metrics_path, state.metrics_bytes)
    elif metrics_path.exists():
        metrics_path.unlink()

    if config.pretrain_demos > 0 and not state.pretrained:
        # DQfD warm start (its records go to pretrain.jsonl; metrics.jsonl stays online-only)
        with RunFolder(run).append_jsonl("pretrain.jsonl", fresh=True) as pfile:

            def plog(rec: dict) -> None:
                pfile.write(rec)
                if progress is not None:
                    progress(rec)

            collect_demonstrations(learner, env, config, seed, state, plog)
            pretrain(learner, config, plog)
        state.pretrained = True
        state.metrics_bytes = metrics_path.stat().st_size if metrics_path.exists() else 0
        save_checkpoint(run, learner, state, config.keep_checkpoints)
    nstep = NStepAccumulator(config.n_step, config.gamma)
    t_log, steps_log, updates_log = time.perf_counter(), state.env_steps, learner.updates
    t_upd = 0.0
    window = state.log_window
    losses: list[float] = list(window.get("loss", []))
    qs: list[float] = list(window.get("mean_q", []))
    margins: list[float] = list(window.get("margin_loss", []))
    killed = False
    with RunFolder(run).append_jsonl(metrics_path.name) as mfile:

        def log(rec: dict) -> None:
            mfile.write(rec)
            if progress is not None:
                progress(rec)

        while state.env_steps < config.total_steps and not killed:
            obs, info = env.reset(seed=episode_seed(seed, state.episodes))
            cloud = learner.encode(obs, env)
            ep_return, ep_learn, ep_len, term, trunc = 0.0, 0.0, 0, False, False
            while learner.n_actions(cloud) > 0:
                warm = state.env_steps < config.learning_starts
                eps = 1.0 if warm else linear_epsilon(state.env_steps, config)
                a = learner.act(cloud, eps, config.prefill_teacher_prob if warm else 0.0)
                prev_info = info
                interrupt.check()  # a Ctrl-C swallowed during the last step stops the run here
                obs, reward, term, trunc, info = env.step(learner.env_action(cloud, a))
                next_cloud = learner.encode(obs, env)
                state.env_steps += 1
                ep_return += float(reward)
                r_learn = shaped_reward(reward, prev_info, info, config)
                ep_learn += r_learn
                ep_len += 1
                over = (
                    term
                    or trunc
                    or learner.n_actions(next_cloud) == 0
                    or state.env_steps >= config.total_steps
                )
                for c, act_i, g, nc, te, disc in nstep.push(cloud, a, r_learn, next_cloud, bool(term), over):
                    learner.store(c, act_i, g, nc, te, disc)
                if state.env_steps >= config.learning_starts and len(learner.buffer) > 0:
                    t0 = time.perf_counter()
                    loss, mq, _ = learner.train_step()
                    t_upd += time.perf_counter() - t0
                    losses.append(loss)
                    qs.append(mq)
                    if learner.last_margin_loss is not None:
                        margins.append(learner.last_margin_loss)
                if state.env_steps % config.target_update_steps == 0:
                    learner.sync_target()
                if state.env_steps % config.log_every == 0:
                    now = time.perf_counter()
                    dt = max(now - t_log, 1e-9)
                    log(
                        {
                            "kind": "train",
                            "step": state.env_steps,
                            "updates": learner.updates,
                            "loss": float(np.mean(losses)) if losses else None,
                            "mean_q": float(np.mean(qs)) if qs else None,
                            "margin_loss": float(np.mean(margins)) if margins else None,
                            "epsilon": eps,
                            "buffer": len(learner.buffer),
                            "mean_points": learner.buffer.mean_points(),
                            "env_steps_per_s": (state.env_steps - steps_log) / dt,
                            "updates_per_s": ((learner.updates - updates_log) / t_upd) if t_upd else None,
                        }
                    )
                    t_log, steps_log, updates_log, t_upd = now, state.env_steps, learner.updates, 0.0
                    losses, qs, margins = [], [], []
                if stop_at_step is not None and state.env_steps >= stop_at_step:
                    killed = True
                    break
                if over:
                    break
                cloud = next_cloud
            if killed:
                break
            log(
                {
                    "kind": "episode",
                    "step": state.env_steps,
                    "episode": state.episodes,
                    "return": ep_return,
                    "learner_return": ep_learn,
                    "decisions": ep_len,
                    "terminated": bool(term),
                    "truncated": bool(trunc),
                    **{k: _num(info.get(k)) for k in ("explored_ratio", "path_length_m", "collisions")},
                }
            )
            state.episodes += 1
            done = state.env_steps >= config.total_steps
            if done or state.env_steps - state.last_checkpoint_step >= config.checkpoint_every:
                state.last_checkpoint_step = state.env_steps
                state.metrics_bytes = mfile.size()
                state.log_window = {"loss": losses, "mean_q": qs, "margin_loss": margins}
                save_checkpoint(run, learner, state, config.keep_checkpoints)
    if hasattr(env, "close"):
        env.close()
    if not killed:
        learner.save_weights(run / learner.weights_file)
        try:
            plot_learning_curve(metrics_path, run / "learning_curve.png")
        except ImportError:  # matplotlib missing: the metrics file is still there
            pass
        except (OSError, ValueError) as exc:  # the run and its weights are saved: no figure is no error
            warnings.warn(
                f"{run / 'learning_curve.png'} was not drawn ({exc}); the run finished and its metrics "
                f"are in {metrics_path}",
                Frontier4DWarning,
                stacklevel=2,
            )
    return {
        "env_steps": state.env_steps,
        "episodes": state.episodes,
        "updates": learner.updates,
        "killed": killed,
        "run": str(run),
    }


def _num(v: Any) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None
