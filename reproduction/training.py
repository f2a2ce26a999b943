"""Training one trial (:func:`run_trial`), and the process of one local trial
(``python -m reproduction.training --trial SPEC --root ROOT``, started by the scheduler).

A trial: build the tuned example with the trial's overrides, train until the experiment's stop
condition (recording the learning curve: training return every iteration, for PPO also its policies'
mean entropy, the greedy evaluation return whenever the YAML's ``evaluation_interval`` runs one),
checkpoint, then evaluate the checkpoint
greedily on :data:`~reproduction.trials.FINAL_EVAL_EPISODES` episodes from the fixed seed
:data:`~reproduction.trials.FINAL_EVAL_SEED`. A trial with resume points saves one every
``resume_every_s`` seconds of training (:mod:`~reproduction.resume`), and one when it is asked to stop.
Checkpoints and logs stay under ``results/campaign/`` (not committed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import ray
import torch

from reproduction.markers import write_marker
from reproduction.records import SCHEMA, experiment_of, git_state, keep_modules, machine, work_dir, write_result
from reproduction.resume import hash_seed, resume_dir, resume_point, save_resume_point
from reproduction.trials import FINAL_EVAL_EPISODES, FINAL_EVAL_SEED, Trial
from rllib_damarl.algorithms.dama_ddpg import COMPONENT_JOINT_REPLAY_BUFFER, JointEnvRunner
from rllib_damarl.algorithms.dama_ppo import COMPONENT_LEARNER_RNG, DAMAPPOEnvRunner
from rllib_damarl.analysis import evaluation
from rllib_damarl.integration.env_state import COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.tune import experiment_file as ef
from rllib_damarl.tune.stop_conditions import reached

RESUME_EVERY_S = 600.0  # a local trial's resume point: every 10 minutes of training


def _number(v) -> float | None:
    try:
        return None if v is None else round(float(v), 4)
    except (TypeError, ValueError):
        return None


def policy_entropy(result: dict) -> float | None:
    """The mean over the trained modules of their action distributions' entropy in this iteration's
    update (RLlib's ``entropy`` learner metric: PPO reports it, DAMA-DDPG does not)."""
    values = [m["entropy"] for m in result.get("learners", {}).values() if isinstance(m, dict) and "entropy" in m]
    return _number(sum(values) / len(values)) if values else None


def _task_metrics(env_runner_results: dict) -> dict:
    """The EpisodeMetrics of an env-runner result (touches, success/crash/stuck rates)."""
    keys = ("touches_per_episode", "success_rate", "crash_rate", "stuck_rate")
    return {k: _number(env_runner_results[k]) for k in keys if k in env_runner_results}


class TrialStopped(Exception):
    """A trial asked to stop (SIGTERM or SIGINT with ``stop_on_signals``) stopped after an iteration, its
    resume point saved."""

    EXIT_CODE = 3  # of a trial process that stopped so


def run_trial(
    trial: Trial,
    experiment: dict,
    workdir: Path,
    *,
    own_ray: bool = True,
    resume_every_s: float | None = RESUME_EVERY_S,
    stop_on_signals: bool = False,
    log: Callable[[str], None] = print,
) -> dict:
    """Trains and evaluates one trial; returns its result record (see the module docstring).

    ``resume_every_s``: save a resume point after the first iteration that ends this many seconds
    of training after the last one (None: never; a trial then also ignores an existing one).
    ``stop_on_signals`` (in the main thread of a trial's own process): SIGTERM or SIGINT make the
    trial stop after the iteration in progress: it saves a resume point (if it saves any) and raises
    :class:`TrialStopped`. (Installed after Ray starts: ``ray.init`` sets its own SIGTERM handler.)
    """
    torch.set_num_threads(1)
    config = ef.build_config(trial.experiment, experiment)
    workdir.mkdir(parents=True, exist_ok=True)
    git = git_state()  # the code it starts with
    config.validate()  # (DAMA-PPO's validate() chooses its env runner)
    runner = config.env_runner_cls if isinstance(config.env_runner_cls, type) else None
    ddpg, ppo = (runner is not None and issubclass(runner, cls) for cls in (JointEnvRunner, DAMAPPOEnvRunner))
    if resume_every_s is not None and not (ddpg or ppo):
        log(f"{trial.name}: no resume points (they need DAMA-DDPG's JointEnvRunner or DAMAPPOEnvRunner)")
        resume_every_s = None
    progress = resume_point(trial, experiment, workdir, git, log) if resume_every_s is not None else None
    if resume_every_s is not None:  # the sampling state too, in resume points only (not the final checkpoint)
        config.training(store_envs_in_checkpoints=True, **({"store_buffer_in_checkpoints": True} if ddpg else {}))
    if own_ray:
        start_local_ray(1, log=log, log_to_driver=False)
    asked: list[int] = []  # signals received
    if stop_on_signals:
        for signum in (signal.SIGTERM, signal.SIGINT):
            signal.signal(signum, lambda num, frame: asked.append(num))
    started = progress["started"] if progress else time.strftime("%Y-%m-%dT%H:%M:%S%z")
    curve: list[dict] = progress["curve"] if progress else []
    resumes: list[dict] = progress["resumes"] if progress else []
    t0 = time.time() - (progress["wall_s"] if progress else 0.0)
    algo = None

    def save() -> None:
        nonlocal resume_every_s
        try:
            save_resume_point(
                algo,
                workdir,
                {
                    "trial": trial.spec(),
                    "experiment": experiment,
                    "git": git,
                    "hash_seed": hash_seed(),
                    "started": started,
                    "wall_s": round(time.time() - t0, 1),
                    "curve": curve,
                    "resumes": resumes,
                },
            )
        except ValueError as e:  # e.g. an env that does not pickle: go on without resume points
            log(f"{trial.name}: no resume points: {e}")
            resume_every_s = None

    try:
        algo = config.build_algo()
        if progress:
            algo.restore_from_path(str(resume_dir(workdir) / "checkpoint"))
            resumes.append(
                {
                    "env_steps": curve[-1]["env_steps"] if curve else 0,
                    "wall_s": progress["wall_s"],
                    "at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                }
            )
            log(f"{trial.name}: resumed at {resumes[-1]['env_steps']} env steps ({progress['wall_s']:.0f} s in)")
        saved_at = time.time()
        while True:
            result = algo.train()
            runners = result.get("env_runners", {})
            row = {
                "iteration": int(result["training_iteration"]),
                "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                "wall_s": round(time.time() - t0, 1),
                "train_return": _number(runners.get("episode_return_mean")),
            }
            if (entropy := policy_entropy(result)) is not None:
                row["entropy"] = entropy
            # RLlib repeats the last evaluation's results in later iterations: take them when one ran.
            evaluated = (
                result.get("evaluation", {}).get("env_runners")
                if (config.evaluation_interval and row["iteration"] % config.evaluation_interval == 0)
                else None
            )
            if evaluated and "episode_return_mean" in evaluated:
                row["eval_return"] = _number(evaluated["episode_return_mean"])
                row.update({f"eval_{k}": v for k, v in _task_metrics(evaluated).items()})
                log(json.dumps(row))
            curve.append(row)
            if reached(result, experiment["stop"]):
                break
            if asked:
                if resume_every_s is not None:
                    save()
                raise TrialStopped(
                    f"{trial.name} stopped at {row['env_steps']} env steps"
                    + (" (resume point saved)" if resume_every_s is not None else "")
                )
            if resume_every_s is not None and time.time() - saved_at >= resume_every_s:
                save()
                saved_at = time.time()
        checkpoint = algo.save_to_path(
            str(workdir / "checkpoint"),
            state=algo.get_state(
                not_components=[
                    COMPONENT_JOINT_REPLAY_BUFFER,
                    COMPONENT_ENV_RUNNER_ENVS,
                    COMPONENT_EVAL_ENV_RUNNER_ENVS,
                    COMPONENT_LEARNER_RNG,
                ]
            ),
        )
    finally:
        if algo is not None:
            algo.stop()
        if own_ray:
            ray.shutdown()
    train_s = time.time() - t0
    final = evaluation.evaluate(checkpoint, episodes=FINAL_EVAL_EPISODES, seed=FINAL_EVAL_SEED)
    return {
        "schema": SCHEMA,
        "trial": trial.spec(),
        "experiment": experiment,
        "seed": trial.seed,
        "env_steps": curve[-1]["env_steps"],
        "final_eval": {
            "episodes": FINAL_EVAL_EPISODES,
            "seed": FINAL_EVAL_SEED,
            **{k: v for k, v in final.items() if k not in ("checkpoint",)},
        },
        "curve": curve,
        "wall_s": round(time.time() - t0, 1),
        "train_wall_s": round(train_s, 1),
        "started": started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "git": git,
        "machine": machine(),
        "checkpoint": str(checkpoint),
        **({"resumed": resumes} if resumes else {}),
    }


def trial_process(spec: str, root: str, resume_every_s: float | None = RESUME_EVERY_S) -> int:
    """The process of one local trial: marker, training, result file (then its resume point goes).
    SIGTERM or SIGINT stops it after the iteration in progress, with a resume point."""
    trial, root_path = Trial.from_spec(json.loads(spec)), Path(root)
    marker = write_marker(trial, root_path, os.getpid())
    try:
        try:
            record = run_trial(
                trial,
                experiment_of(trial, root_path),
                work_dir(trial, root_path),
                resume_every_s=resume_every_s,
                stop_on_signals=True,
            )
        except TrialStopped as e:
            print(e, flush=True)
            return TrialStopped.EXIT_CODE
        keep_modules(trial, record["checkpoint"], root_path)
        print(f"written: {write_result(trial, record, root_path)}", flush=True)
        shutil.rmtree(resume_dir(work_dir(trial, root_path)), ignore_errors=True)
    finally:
        marker.unlink(missing_ok=True)
    return 0


def trial_command(trial: Trial, root: Path, resume_every_s: float | None) -> list[str]:
    """The command line of :func:`main` that runs ``trial`` in a process of its own."""
    return [
        sys.executable,
        "-m",
        "reproduction.training",
        "--trial",
        json.dumps(trial.spec()),
        "--root",
        str(root),
        "--resume-every",
        str(-1 if resume_every_s is None else resume_every_s),
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="one campaign trial (internal: started by `python -m reproduction run`)")
    p.add_argument("--trial", required=True)
    p.add_argument("--root", required=True)
    p.add_argument("--resume-every", type=float, default=RESUME_EVERY_S, help="seconds (negative: no resume points)")
    args = p.parse_args(argv)
    return trial_process(args.trial, args.root, None if args.resume_every < 0 else args.resume_every)


if __name__ == "__main__":
    sys.exit(main())
