"""The ``damarl`` command (also ``python -m rllib_damarl``).

    damarl examples
    damarl train FILE.yaml|EXAMPLE [--stop KEY=VAL] [--set KEY=VAL ...] [--num-samples N] [--address ADDR]
                 [--storage DIR]
                 [--resume] [--show-config] [--verbose 0-3]
    damarl evaluate CHECKPOINT [--episodes N] [--action-delay D] [--observation-delay D] [--render OUT.gif] [--json OUT]
    damarl crossplay CKPT CKPT [CKPT ...] [--episodes N] [--out DIR]
    damarl robustness CKPT [CKPT ...] --action-delay 0..8 [--action-delay random:0-4] [--episodes N] [--out DIR]
    damarl plot RESULTS_DIR [--out DIR]

(The paper's reproduction campaigns run from a checkout: ``python -m reproduction``.)

Errors (unknown env or algorithm, unknown config key, malformed YAML, bad override, missing
checkpoint, ...) print one line naming the problem and exit with status 2. Ctrl-C on ``damarl train``
checkpoints every running trial, then exits with status 130 (SIGTERM: the same, status 143);
``--resume`` continues the run.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import shutil
import signal
import sys
import warnings
from pathlib import Path
from typing import Any

from rllib_damarl._version import __version__
from rllib_damarl.analysis import evaluation, plotting, robustness
from rllib_damarl.analysis.evaluation import CheckpointError, WorldError
from rllib_damarl.delays.config import each_choice
from rllib_damarl.integration.env_config import trial_name
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.integration.policy_loading import checkpoint_problem, damaged_file
from rllib_damarl.tune import experiment_file as ef
from rllib_damarl.tune import tuned_examples
from rllib_damarl.tune.callbacks import Interruption, ProgressTable
from rllib_damarl.tune.experiment_file import ExperimentFileError
from rllib_damarl.tune.stop_conditions import StopOn, check_stop

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # as a shell reports a process ended by Ctrl-C (128 + SIGINT)
EXIT_TERMINATED = 143  # ended by SIGTERM (128 + 15), after the trials checkpointed


class CLIError(Exception):
    """A problem the user can fix; printed as one line, exit status 2."""

    status = EXIT_USAGE


class StorageFull(CLIError):
    """The disk under ``--storage`` filled up during a run; one line, exit status 1 (a failed run)."""

    status = 1


def _delay_value(text: str) -> Any:
    """``2``, ``1.5``, ``0.4s`` (seconds) or ``agent=2,other=0`` (per agent or policy)."""
    import yaml

    def one(v: str):
        v = v.strip()
        try:
            return yaml.safe_load(v)
        except yaml.YAMLError:
            raise CLIError(f"bad delay {text!r}") from None

    if "=" in text:
        out = {}
        for part in text.split(","):
            if "=" not in part:
                raise CLIError(f"bad delay {text!r}: expected KEY=VALUE,KEY=VALUE")
            k, v = part.split("=", 1)
            if k.strip() in out:  # a dict would keep the last one silently
                raise CLIError(f"bad delay {text!r}: {k.strip()!r} is given twice")
            out[k.strip()] = one(v)
        return out
    return one(text)


def _check_writable(flag: str, value: str, directory: bool = False) -> None:
    """That ``value`` (given with ``flag``) can be written, as a file or (``directory``) a directory:
    it is one already, or its nearest existing ancestor is a writable directory. Checked before any
    Ray start or episode, creating nothing."""
    path = Path(value).resolve()
    kind = "directory" if directory else "file"
    if path.exists():
        if path.is_dir() != directory:
            raise CLIError(f"{flag} {value}: {path} is a {'file' if directory else 'directory'}, not a {kind}")
        if not os.access(path, os.W_OK | (os.X_OK if directory else 0)):
            raise CLIError(f"{flag} {value}: {path} is not writable")
        return
    existing = path.parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise CLIError(f"{flag} {value}: {existing} is a file, so {path} cannot be a {kind}")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise CLIError(f"{flag} {value}: {existing} is not writable")


def _check_episodes_and_seed(episodes: int, seed: int) -> None:
    if episodes < 1:
        raise CLIError(f"--episodes must be >= 1, got {episodes}")
    if seed < 0:
        raise CLIError(f"--seed must be a whole number >= 0, got {seed}")


def _check_resumable(path: Path) -> None:
    """For ``--resume``: that the experiment directory ``path``, where it exists and holds anything,
    is one Tune can restore (else a fresh run would start a second trial beside the old one): its
    Tuner and experiment state whole, and each trial's last checkpoint usable (else the restore fails
    inside the trial)."""
    from ray import tune

    if not path.is_dir() or not any(path.iterdir()):
        return  # nothing to resume: the experiment starts afresh
    if not tune.Tuner.can_restore(str(path)):
        raise CLIError(
            f"--resume: {path} holds no Tune experiment state (the run ended before Tune saved it, e.g. on a "
            "full disk), so it cannot be resumed and a fresh run would add a second trial beside it; move it "
            "away to start afresh"
        )
    states = sorted(path.glob("experiment_state-*.json"))[-1:]  # the one Tune restores from (the newest name)
    bad = damaged_file([path / "tuner.pkl", *states])
    if bad is not None:
        raise CLIError(
            f"--resume: Tune's experiment state {bad[0]} is {bad[1]}, so {path} cannot be resumed (a full disk "
            "cuts such a file short); move it away to start afresh"
        )
    for trial in sorted(p for p in path.iterdir() if p.is_dir()):
        checkpoints = sorted(trial.glob("checkpoint_*"))
        problem = checkpoint_problem(checkpoints[-1], everything=True) if checkpoints else None
        if problem is not None:
            raise CLIError(f"--resume: the last checkpoint of trial {trial.name}, {checkpoints[-1].name}, {problem}")


def _no_space(error: BaseException | None) -> bool:
    """Whether ``error`` (or what caused it: Tune and Ray wrap a trial's error) is a full disk."""
    seen = set()
    while error is not None and id(error) not in seen:
        seen.add(id(error))
        if isinstance(error, OSError) and error.errno == errno.ENOSPC:
            return True
        if "No space left on device" in str(error):
            return True
        error = getattr(error, "cause", None) or error.__cause__ or error.__context__
    return False


def _is_full(storage: Path) -> bool:
    """Whether the file system under ``storage`` is (all but) full: less than 1 MiB left to write."""
    try:
        return shutil.disk_usage(storage).free < 2**20
    except OSError:
        return False


def _check_cpus(at: str, config, num_cpus: int) -> None:
    """A trial reserves its CPUs before it starts (the learner's and one per env runner): on a local
    Ray with fewer, Tune would wait for them forever."""
    import ray

    needed = config.algo_class.default_resource_request(config).required_resources.get("CPU", 0)
    if ray.is_initialized():
        has, ray_cpus = ray.cluster_resources().get("CPU", 0), "the Ray running in this process has"
    else:
        has, ray_cpus = num_cpus, "the local Ray has --num-cpus"
    if needed > has:
        raise CLIError(
            f"{at}: a trial needs {needed:g} CPUs (the learner's and its env runners'), {ray_cpus} {has:g}: "
            f"give --num-cpus {needed:g}, or num_env_runners: 0 (sampling in the learner's process)"
        )


def _check_reachable(address: str) -> None:
    """For ``host:port``, that something listens there (Ray itself retries for minutes)."""
    import socket

    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or address.startswith("ray://"):
        return  # "auto", "local", a ray:// client address: Ray's own check is quick
    try:
        socket.create_connection((host, int(port)), timeout=3).close()
    except OSError as e:
        raise CLIError(
            f"--address {address}: no Ray cluster there ({e}); start one with `ray start --head`, "
            "or leave --address out for a local Ray"
        ) from None


def cmd_train(args) -> int:
    if args.num_cpus < 1:
        raise CLIError(f"--num-cpus must be >= 1, got {args.num_cpus}")
    experiments = ef.load(args.file)
    stop_overrides = dict(ef.parse_assignment(s) for s in args.stop)
    set_overrides = [ef.parse_assignment(s) for s in args.set]
    if args.experiment:
        if args.experiment not in experiments:
            raise CLIError(f"no experiment {args.experiment!r} in {args.file}; it has {sorted(experiments)}")
        experiments = {args.experiment: experiments[args.experiment]}
    plans = []
    for name, exp in experiments.items():
        exp = json.loads(json.dumps(exp))  # a private copy
        exp["config"] = exp.get("config") or {}
        for key, value in set_overrides:
            ef.set_dotted(exp["config"], key[len("config.") :] if key.startswith("config.") else key, value)
        exp["stop"] = {**(exp.get("stop") or {}), **stop_overrides}
        if not exp["stop"]:
            raise CLIError(f"experiment {name!r} has no stop condition; give one in the file or with --stop KEY=VAL")
        try:
            exp["stop"] = check_stop(exp["stop"])
        except ValueError as e:
            raise CLIError(f"experiment {name!r}: {e}") from None
        config = ef.build_config(name, exp)
        for where, variant in each_choice(exp):  # every value of every grid search, checked now
            at = f"experiment {name!r}{f' ({where} of its grid_search)' if where else ''}"
            try:
                variant_config = ef.build_config(name, variant)
                variant_config.validate()
            except ValueError as e:
                raise CLIError(f"{at}: {e}") from None
            if not args.address:  # the local Ray: the one running in this process, or the one started here
                _check_cpus(at, variant_config, args.num_cpus)
        plans.append((name, exp, config))
    num_samples = args.num_samples
    if num_samples is not None and num_samples < 1:
        raise CLIError(f"--num-samples must be >= 1, got {num_samples}")
    _check_writable("--storage", args.storage, directory=True)
    if args.resume:
        for name, _, _ in plans:
            _check_resumable(Path(args.storage).resolve() / name)

    import ray
    import torch

    torch.set_num_threads(1)
    if args.show_config:
        for name, _, config in plans:
            print(f"{name}: settings other than {type(config).__name__}'s defaults")
            for key, value in _changed_settings(config).items():
                print(f"  {key}: {value}")
    if args.address:
        _check_reachable(args.address)  # also when Ray already runs in this process (then it is used)
    owns_ray = not ray.is_initialized()
    if owns_ray and args.address:
        try:
            ray.init(address=args.address)
        except ConnectionError as e:
            raise CLIError(
                f"--address {args.address}: no Ray cluster to connect to ({e}); start one with "
                "`ray start --head`, or leave --address out for a local Ray"
            ) from None
    elif owns_ray:
        start_local_ray(args.num_cpus)
    storage = Path(args.storage).resolve()
    interruption = Interruption()
    summary, errors = [], []
    try:
        with interruption.handling_signals():
            summary, errors = _run_plans(plans, args, storage, num_samples, interruption)
    except Exception as e:
        if _no_space(e) or _is_full(storage):  # Tune may fail later, reading a file the full disk cut short
            raise StorageFull(_storage_full(args, storage)) from None
        raise
    except KeyboardInterrupt:  # the second Ctrl-C (or SIGTERM)
        print(
            f"damarl train: stopped at once; `damarl train {args.file} --resume` continues from the last checkpoints",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if interruption.signal == signal.SIGTERM else EXIT_INTERRUPTED
    finally:
        if owns_ray:
            ray.shutdown()
    for row in summary:
        print(json.dumps(row))
    full = [row["trial"] for row, error in zip(summary, errors) if _no_space(error)]
    if full:
        raise StorageFull(_storage_full(args, storage, full))
    if interruption.requested:
        print(
            f"damarl train: interrupted; every running trial saved a checkpoint. Continue with `{_resume(args)}`",
            file=sys.stderr,
        )
        return EXIT_TERMINATED if interruption.signal == signal.SIGTERM else EXIT_INTERRUPTED
    print(f"results: {storage}  (damarl plot {storage}/{plans[-1][0]})")
    return 1 if any(row["error"] for row in summary) else 0


def _run_plans(plans, args, storage: Path, num_samples, interruption) -> tuple[list[dict], list]:
    """Runs (or with ``--resume`` restores and continues) each experiment with Tune; the trial
    summaries and the trials' errors (None for a trial that ran through)."""
    from ray import tune

    summary, errors = [], []
    for name, exp, config in plans:
        stopper = StopOn(exp["stop"])
        callbacks = [interruption] + ([ProgressTable()] if args.verbose >= 1 else [])
        tune_verbose = max(0, args.verbose - 1)
        path = storage / name
        if args.resume and tune.Tuner.can_restore(str(path)):
            try:
                tuner = tune.Tuner.restore(str(path), trainable=exp["run"], param_space=config, resume_errored=True)
            except Exception as e:  # noqa: BLE001 - a torn experiment state, in one line
                if _no_space(e):
                    raise
                raise CLIError(f"--resume: Tune cannot restore {path} ({ef.first_line(e)})") from None
            run_config = tuner._local_tuner.get_run_config()  # restored from the experiment state; these are live
            run_config.stop, run_config.callbacks, run_config.verbose = stopper, callbacks, tune_verbose
        else:
            tuner = tune.Tuner(
                exp["run"],
                param_space=config,
                tune_config=tune.TuneConfig(
                    num_samples=num_samples or exp.get("num_samples", 1), trial_name_creator=trial_name
                ),
                run_config=tune.RunConfig(
                    name=name,
                    stop=stopper,
                    storage_path=str(storage),
                    verbose=tune_verbose,
                    callbacks=callbacks,
                    checkpoint_config=tune.CheckpointConfig(
                        checkpoint_at_end=exp.get("checkpoint_at_end", True),
                        checkpoint_frequency=int(exp.get("checkpoint_freq", 0)),
                    ),
                    failure_config=tune.FailureConfig(max_failures=int(exp.get("max_failures", 0))),
                ),
            )
        results = tuner.fit()
        if stopper.error is not None:
            raise CLIError(f"experiment {name!r}: {stopper.error}")
        summary.extend(_trial_summary(name, r) for r in results)
        errors.extend(r.error for r in results)
        if interruption.requested:
            break
    return summary, errors


def _resume(args) -> str:
    """The command that continues this run."""
    return f"damarl train {args.file} --resume{'' if args.storage == 'results' else ' --storage ' + args.storage}"


def _storage_full(args, storage: Path, trials: list[str] | None = None) -> str:
    """The one line for a disk that filled up under ``--storage``."""
    which = f" (trials {', '.join(trials)} failed on it)" if trials else ""
    resume = _resume(args)
    return f"no space left on device under --storage {storage}{which}; free some space, then continue with `{resume}`"


def _trial_summary(experiment: str, result) -> dict:
    """One trial's line of the final summary: its last iteration, env steps, return, checkpoint."""
    metrics = result.metrics or {}
    env_runners = metrics.get("env_runners", {})
    return {
        "experiment": experiment,
        "trial": Path(result.path).name if result.path else None,
        "error": str(result.error).splitlines()[0] if result.error else None,
        "iterations": metrics.get("training_iteration"),
        "env_steps": env_runners.get("num_env_steps_sampled_lifetime"),
        "return": metrics.get("evaluation", {})
        .get("env_runners", {})
        .get("episode_return_mean", env_runners.get("episode_return_mean")),
        "checkpoint": result.checkpoint.path if result.checkpoint else None,
    }


def _changed_settings(config) -> dict[str, Any]:
    """The config's settings that differ from its class's defaults (what ``--show-config`` prints)."""
    defaults = type(config)().to_dict()
    out = {}
    for key, value in sorted(config.to_dict().items()):
        if key not in defaults or repr(defaults[key]) != repr(value):
            out[key.lstrip("_")] = value  # e.g. _train_batch_size_per_learner: RLlib's storage of a public setting
    return out


def cmd_examples(args) -> int:
    width = max(len(n) for n in tuned_examples.names())
    for name in tuned_examples.names():
        experiments = ", ".join(ef.load(tuned_examples.path_of(name)))
        print(f"{name:<{width}}  {tuned_examples.summary(name)}\n{'':<{width}}  experiments: {experiments}")
    print(f"\nrun one with `damarl train NAME` (files in {tuned_examples.DIRECTORY})")
    return 0


def cmd_evaluate(args) -> int:
    overrides = {}
    for flag, key in ((args.action_delay, "action_delay"), (args.observation_delay, "observation_delay")):
        if flag is None:
            continue
        value = _delay_value(flag)
        if isinstance(value, str) and value.endswith("s"):
            try:
                overrides[f"{key}_s"] = float(value[:-1])
            except ValueError:
                raise CLIError(f"bad delay {flag!r}") from None
        else:
            overrides[key] = value
    _check_episodes_and_seed(args.episodes, args.seed)
    if args.render and Path(args.render).suffix.lower() != ".gif":
        raise CLIError(f"--render {args.render}: the episode is written as a GIF; give a name ending in .gif")
    for flag, path in (("--json", args.json), ("--render", args.render)):
        if path:  # now, not after the episodes; its directory too
            _check_writable(flag, path)
            Path(path).resolve().parent.mkdir(parents=True, exist_ok=True)
    import torch

    torch.set_num_threads(1)
    result = evaluation.evaluate(
        args.checkpoint,
        episodes=args.episodes,
        delay_overrides=overrides or None,
        seed=args.seed,
        render_to=args.render,
    )
    lines = [f"checkpoint {result['checkpoint']}: {result['episodes']} greedy episodes"]
    for key, v in result.items():
        if isinstance(v, dict) and "mean" in v:
            lines.append(f"  {key}: {v['mean']:.3f} ± {v['std']:.3f}")
    print("\n".join(lines))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def _labels(given: str | None, checkpoints: list[str]) -> list[str]:
    """``--labels`` (one distinct name per checkpoint), else names that tell the checkpoints apart
    (:func:`rllib_damarl.analysis.evaluation.checkpoint_labels`)."""
    if not given:
        return evaluation.checkpoint_labels(checkpoints)
    labels = given.split(",")
    if len(labels) != len(checkpoints):
        raise CLIError(f"--labels has {len(labels)} names for {len(checkpoints)} checkpoints")
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise CLIError(f"--labels names {', '.join(map(repr, twice))} more than once: give each checkpoint its own")
    return labels


def cmd_crossplay(args) -> int:
    if len(args.checkpoints) < 2:
        raise CLIError("crossplay needs at least two checkpoints")
    labels = _labels(args.labels, args.checkpoints)
    _check_episodes_and_seed(args.episodes, args.seed)
    _check_writable("--out", args.out, directory=True)
    import torch

    torch.set_num_threads(1)
    try:
        result = evaluation.crossplay(args.checkpoints, episodes=args.episodes, seed=args.seed)
    except evaluation.CheckpointError:
        raise
    except ValueError as e:
        raise CLIError(str(e)) from None
    metric = result["matrix"][0][0]["metric"]
    header = "| predators \\ prey | " + " | ".join(labels) + " |"
    md = [f"{metric} (mean ± std over {args.episodes} greedy episodes)", "", header, "|" + "---|" * (len(labels) + 1)]
    csv = ["predators,prey,mean,std"]
    for i, row in enumerate(result["matrix"]):
        md.append(f"| {labels[i]} | " + " | ".join(f"{c['mean']:.2f} ± {c['std']:.2f}" for c in row) + " |")
        csv += [f"{labels[i]},{labels[j]},{c['mean']:.4f},{c['std']:.4f}" for j, c in enumerate(row)]
    print("\n".join(md))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "crossplay.md").write_text("\n".join(md) + "\n")
    (out / "crossplay.csv").write_text("\n".join(csv) + "\n")
    print(f"written: {out / 'crossplay.md'}, {out / 'crossplay.csv'}")
    return 0


def cmd_robustness(args) -> int:
    try:
        delays = robustness.parse_delays(args.action_delay or ["0..8"])
    except ValueError as e:
        raise CLIError(str(e)) from None
    _check_episodes_and_seed(args.episodes, args.seed)
    labels = _labels(args.labels, args.checkpoints)
    _check_writable("--out", args.out, directory=True)
    import torch

    torch.set_num_threads(1)
    try:
        result = robustness.robustness(args.checkpoints, delays, episodes=args.episodes, seed=args.seed, labels=labels)
    except ValueError as e:
        if isinstance(e, CheckpointError):
            raise
        raise CLIError(str(e)) from None
    paths = robustness.write(result, args.out)
    print(paths["markdown"].read_text(), end="")
    print("written: " + ", ".join(str(p) for p in paths.values()))
    return 0


def cmd_plot(args) -> int:
    if not Path(args.results_dir).is_dir():
        raise CLIError(f"no such results directory: {args.results_dir}")
    try:
        written = plotting.plot(args.results_dir, args.out)
    except FileNotFoundError as e:
        raise CLIError(str(e)) from None
    print(Path(written["markdown"]).read_text(), end="")
    print(
        f"written: {written['learning_curves']}, {written['delay_sensitivity']}, {written['csv']}, "
        f"{written['markdown']}"
    )
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="damarl", description="Delay-aware multi-agent RL on Ray RLlib")
    p.add_argument("--version", action="version", version=f"rllib-damarl {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="run the experiments of a YAML file or tuned example with Ray Tune")
    t.add_argument("file", help="a YAML file, or the name of a tuned example (damarl examples lists them)")
    t.add_argument("--stop", action="append", default=[], metavar="KEY=VAL", help="override a stop condition")
    t.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VAL",
        help="override a config key (dotted for nesting, e.g. env_config.N=4)",
    )
    t.add_argument("--experiment", help="run only this experiment of the file")
    t.add_argument("--num-samples", type=int, default=None, help="Tune samples (seeds) per grid point")
    t.add_argument("--address", default=None, help="an existing Ray cluster, e.g. auto (default: local Ray)")
    t.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    t.add_argument("--storage", default="results", help="Tune storage directory (default: results)")
    t.add_argument(
        "--verbose",
        type=int,
        default=1,
        choices=range(4),
        help="0: the final summary only; 1 (default): a line per trial iteration (env steps, training "
        "and greedy return, s/iter); 2: and Tune's status table; 3: and each trial's config",
    )
    t.add_argument("--show-config", action="store_true", help="print each experiment's non-default settings first")
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue the experiments of a run that was interrupted (Ctrl-C) or failed, from the trials' "
        "last checkpoints; experiments with nothing to resume start afresh",
    )
    t.set_defaults(func=cmd_train)
    ex = sub.add_parser("examples", help="list the tuned examples that ship with the package")
    ex.set_defaults(func=cmd_examples)

    e = sub.add_parser("evaluate", help="greedy episodes of a checkpoint")
    e.add_argument("checkpoint")
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--action-delay", help="evaluate under another action delay: 2, 1.5, 0.4s or agent=2,other=0")
    e.add_argument("--observation-delay", help="evaluate under another observation delay")
    e.add_argument("--render", metavar="OUT.gif", help="write the first episode as a GIF")
    e.add_argument("--json", metavar="OUT.json", help="write the results as JSON")
    e.add_argument("--seed", type=int, default=0)
    e.set_defaults(func=cmd_evaluate)
    c = sub.add_parser("crossplay", help="predators of one run against prey of another (the paper's Table II)")
    c.add_argument("checkpoints", nargs="+")
    c.add_argument("--labels", help="comma-separated names for the checkpoints")
    c.add_argument("--episodes", type=int, default=50)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--out", default="results/crossplay")
    c.set_defaults(func=cmd_crossplay)
    rb = sub.add_parser("robustness", help="greedy return of checkpoints under test delays (robustness curves)")
    rb.add_argument("checkpoints", nargs="+")
    rb.add_argument(
        "--action-delay",
        action="append",
        metavar="DELAYS",
        help="test delays: 3, 0..8, 0,2,4, random:0-4 (per step), episode:0-4 (default 0..8)",
    )
    rb.add_argument("--episodes", type=int, default=100)
    rb.add_argument("--seed", type=int, default=0)
    rb.add_argument("--labels", help="comma-separated names for the checkpoints")
    rb.add_argument("--out", default="results/robustness")
    rb.set_defaults(func=cmd_robustness)
    pl = sub.add_parser("plot", help="learning curves and delay sensitivity from Tune results")
    pl.add_argument("results_dir")
    pl.add_argument("--out", default=None, help="output directory (default: RESULTS_DIR)")
    pl.set_defaults(func=cmd_plot)
    return p


def _warnings_in_one_line(command: str, show):
    """A ``warnings.showwarning`` that prints the package's own warnings (a passed-over checkpoint, a
    skipped result file) as ``damarl COMMAND: warning: ...``, one line each, and others as ``show`` does."""
    package = str(Path(__file__).resolve().parent)

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if not str(Path(filename).resolve()).startswith(package):
            return show(message, category, filename, lineno, file, line)
        print(f"damarl {command}: warning: {message}", file=file or sys.stderr)

    return showwarning


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # as `python -m` has it: a user's env module in the current directory
    with warnings.catch_warnings():
        warnings.showwarning = _warnings_in_one_line(args.command, warnings.showwarning)
        try:
            return args.func(args)
        except (CLIError, ExperimentFileError, CheckpointError, WorldError) as e:
            print(f"damarl {args.command}: error: {e}", file=sys.stderr)
            return e.status if isinstance(e, CLIError) else EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
