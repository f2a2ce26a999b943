"""Tuned-example YAML files in RLlib's old format, turned into AlgorithmConfigs for Ray Tune.

A file holds one or more experiments::

    experiment-name:
      env: damarl/mpe_spread          # a registered env name, or module:Class (a MultiAgentEnv)
      run: DAMADDPG                   # a registered trainable (DAMADDPG, PPO, SAC, ...)
      stop: {num_env_steps_sampled_lifetime: 625000}
      num_samples: 3                  # optional: num_samples, checkpoint_freq, checkpoint_at_end, max_failures
      config:
        env_config: {N: 3}
        # delays (as in with_delays): action_delay, observation_delay, action_delay_s,
        # observation_delay_s, initial_action, rounding, dt, aware, observe_delay
        action_delay: {grid_search: [0, 1, 2]}
        # policies and the agent-to-policy mapping, without code:
        policies: [predator, prey]                  # default: one policy per agent, named after it
        policy_mapping: {"adversary_*": predator, "agent_*": prey}   # ids or fnmatch patterns
        policy_overrides: {prey: {centralized_critic: false}}         # per-policy config overrides
        policies_to_train: [predator]               # default: all; the others stay frozen
        load_policies: {prey: results/prey/checkpoint}              # start policies from a checkpoint
        # anything else: AlgorithmConfig fields, e.g. actor_lr, gamma, num_env_runners, evaluation_interval
        actor_lr: 0.01

``{grid_search: [...]}`` may appear anywhere in ``config`` (Tune resolves it per trial). Errors are
:class:`ExperimentFileError` with one line naming the problem.
"""

from __future__ import annotations

import copy
import fnmatch
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.registry import ALGORITHMS
from ray.tune.registry import TRAINABLE_CLASS, _global_registry

from rllib_damarl.delays.config import DELAY_KEYWORDS, first_choice
from rllib_damarl.integration.callbacks import EpisodeMetrics
from rllib_damarl.integration.env_factory import make_env, resolve_env_name
from rllib_damarl.integration.policy_loading import LoadPolicies
from rllib_damarl.integration.with_delays import with_delays
from rllib_damarl.tune import tuned_examples
from rllib_damarl.tune.registration import ensure_registered

DELAY_KEYS = (*DELAY_KEYWORDS, "aware", "observe_delay")  # a YAML config's delay fields
EXPERIMENT_KEYS = {
    "env",
    "run",
    "stop",
    "config",
    "num_samples",
    "checkpoint_freq",
    "checkpoint_at_end",
    "max_failures",
}


class ExperimentFileError(ValueError):
    """A tuned-example file or override that cannot be used (the message names the problem)."""


class PolicyMapping:
    """``policy_mapping_fn`` from a table: exact agent ids first, then fnmatch patterns in order."""

    def __init__(self, table: Mapping[str, str]):
        self.table = dict(table)

    def __call__(self, agent_id, episode=None, **kwargs) -> str:
        key = str(agent_id)
        if key in self.table:
            return self.table[key]
        for pattern, policy in self.table.items():
            if fnmatch.fnmatchcase(key, pattern):
                return policy
        raise ValueError(f"policy_mapping has no entry or pattern for agent {agent_id!r}")

    def __repr__(self) -> str:
        return f"PolicyMapping({self.table!r})"


def locate(file: str | Path) -> Path:
    """The YAML file ``file`` names: a path, else a shipped tuned example (``quickstart``)."""
    path = Path(file)
    if path.is_file():
        return path
    try:
        return tuned_examples.path_of(str(file))
    except KeyError:
        raise ExperimentFileError(
            f"no such file or tuned example: {file}; the tuned examples are "
            f"{', '.join(tuned_examples.names())} (damarl examples)"
        ) from None


def load(file: str | Path) -> dict[str, dict]:
    """Reads the experiments of a YAML file or shipped tuned example
    (``{name: {env, run, stop, config, ...}}``), each checked by :func:`check_experiment`."""
    path = locate(file)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ExperimentFileError(f"{path}: not UTF-8 text (byte {e.start} is {e.object[e.start]:#04x})") from None
    except OSError as e:
        raise ExperimentFileError(f"{path}: cannot be read ({e.strerror or e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        problem = getattr(e, "problem", None) or (str(e).splitlines() or [type(e).__name__])[0]
        context = getattr(e, "context", None)  # e.g. "expected a single document in the stream"
        problem = f"{context}, {problem}" if context else problem
        raise ExperimentFileError(f"{path}: malformed YAML{at}: {problem}") from None
    if not isinstance(data, dict) or not data:
        raise ExperimentFileError(f"{path}: expected a mapping of experiment names to {{env, run, stop, config}}")
    for name, exp in data.items():
        check_experiment(f"{path}: experiment {name!r}", exp)
    return data


def _is_count(value: Any, least: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= least


def check_experiment(where: str, exp: Any) -> None:
    """That ``exp`` has an experiment's structure: a mapping of known keys with an env and a run,
    ``stop`` and ``config`` mappings (or empty), ``num_samples`` a whole number >= 1 and
    ``checkpoint_freq`` one >= 0. ``where`` begins each error message."""
    if not isinstance(exp, Mapping):
        raise ExperimentFileError(f"{where} must be a mapping with env, run, stop, config, got {exp!r}")
    if "storage_path" in exp:
        raise ExperimentFileError(
            f"{where}: storage_path is not read from the file; damarl train writes under --storage DIR"
        )
    unknown = set(exp) - EXPERIMENT_KEYS
    if unknown:
        raise ExperimentFileError(f"{where} has unknown keys {sorted(unknown)}; allowed: {sorted(EXPERIMENT_KEYS)}")
    for key in ("stop", "config"):
        if exp.get(key) is not None and not isinstance(exp[key], Mapping):
            raise ExperimentFileError(f"{where}: {key} must be a mapping (KEY: VALUE lines), got {exp[key]!r}")
    for key in ("env", "run"):
        if key not in exp and not (key == "env" and "env" in (exp.get("config") or {})):
            raise ExperimentFileError(f"{where} has no {key!r}")
    for key, least in (("num_samples", 1), ("checkpoint_freq", 0), ("max_failures", 0)):
        if key in exp and not _is_count(exp[key], least):
            raise ExperimentFileError(f"{where}: {key} must be a whole number >= {least}, got {exp[key]!r}")
    if "checkpoint_at_end" in exp and not isinstance(exp["checkpoint_at_end"], bool):
        raise ExperimentFileError(f"{where}: checkpoint_at_end must be true or false, got {exp['checkpoint_at_end']!r}")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` (VALUE parsed as YAML, so numbers, lists and dicts work)."""
    if "=" not in text:
        raise ExperimentFileError(f"bad override {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ExperimentFileError(f"bad override {text!r}: empty key")
    try:
        return key, yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        raise ExperimentFileError(f"bad override {text!r}: value is not valid YAML") from None


def set_dotted(target: dict, key: str, value: Any) -> None:
    """``set_dotted(cfg, "env_config.N", 4)`` sets ``cfg["env_config"]["N"] = 4`` (creating the
    mappings on the way). Raises ExperimentFileError for an empty part of the key, or a part on the way
    that holds something other than a mapping."""
    parts = key.split(".")
    if not all(parts):
        raise ExperimentFileError(f"bad override {key!r}: an empty part between dots")
    node = target
    for i, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ExperimentFileError(
                f"bad override {key!r}: {'.'.join(parts[: i + 1])} is {node!r}, not a mapping of further keys"
            )
    node[parts[-1]] = value


def algorithm_class(run: str):
    ensure_registered()  # ray.shutdown() may have emptied Tune's registry since the import
    if isinstance(run, str) and _global_registry.contains(TRAINABLE_CLASS, run):
        cls = _global_registry.get(TRAINABLE_CLASS, run)
    elif isinstance(run, str) and run in ALGORITHMS:
        cls = ALGORITHMS[run]()[0]
    else:
        raise ExperimentFileError(
            f"unknown algorithm {run!r}: not a registered trainable "
            "(DAMADDPG, PPO, SAC, ... or a name given to ray.tune.register_trainable)"
        )
    if not (isinstance(cls, type) and issubclass(cls, Algorithm)):
        raise ExperimentFileError(f"{run!r} is a Tune trainable but not an RLlib Algorithm")
    return cls


def resolve_env(name: str, env: Any) -> str:
    """The env of experiment ``name`` as :func:`rllib_damarl.integration.env_factory.resolve_env_name` resolves it
    (a registered name, ``module:Class`` or a gymnasium id)."""
    if not isinstance(env, str):
        raise ExperimentFileError(
            f"experiment {name!r}: env must be a name (a registered env, a gymnasium id or module:Class), got {env!r}"
        )
    try:
        return resolve_env_name(env)
    except ValueError as e:
        raise ExperimentFileError(f"experiment {name!r}: {e}") from None


def first_line(e: BaseException) -> str:
    """An exception in one line: its type and the first line of its message."""
    return f"{type(e).__name__}: {(str(e).strip().splitlines() or [''])[0]}".rstrip(": ")


def probe_agents(name: str, env: str, env_config: Mapping[str, Any]) -> list[str]:
    """The agent ids of experiment ``name``'s env, built once with ``env_config`` (grid searches at
    their first value). Whatever the env's constructor raises (a user's env may raise anything), and
    an env without agents, is an ExperimentFileError in one line naming the env."""
    try:
        probe = make_env(env, first_choice(env_config))
    except (ValueError, TypeError) as e:  # the env's own word on its settings
        raise ExperimentFileError(f"experiment {name!r}: env {env!r} with env_config {env_config!r}: {e}") from None
    except Exception as e:  # noqa: BLE001 - any other failure of the env's constructor, named
        raise ExperimentFileError(
            f"experiment {name!r}: env {env!r} with env_config {env_config!r} failed to build: {first_line(e)}"
        ) from None
    try:
        agents = [str(a) for a in (getattr(probe, "possible_agents", None) or getattr(probe, "agents", None) or [])]
    finally:
        probe.close()
    if not agents:
        raise ExperimentFileError(
            f"experiment {name!r}: env {env!r} has no agents (its possible_agents and agents are empty); "
            "a multi-agent env needs at least one"
        )
    return agents


def build_config(name: str, exp: Mapping[str, Any]):
    """The AlgorithmConfig of one experiment (search spaces left for Tune to resolve)."""
    ensure_registered()  # ray.shutdown() may have emptied Tune's registry since the import
    check_experiment(f"experiment {name!r}", exp)
    cfg = copy.deepcopy(dict(exp.get("config") or {}))
    env = resolve_env(name, cfg.pop("env", None) or exp.get("env"))
    config = algorithm_class(exp["run"]).get_default_config()
    env_config = cfg.pop("env_config", {}) or {}
    delays = {k: cfg.pop(k) for k in DELAY_KEYS if k in cfg}
    policies = cfg.pop("policies", None)
    mapping = cfg.pop("policy_mapping", None)
    overrides = cfg.pop("policy_overrides", None) or {}
    to_train = cfg.pop("policies_to_train", None)
    load_policies = cfg.pop("load_policies", None)
    unknown = [k for k in cfg if not hasattr(config, k)]
    if unknown:
        raise ExperimentFileError(f"experiment {name!r}: unknown config key(s) {unknown} for {exp['run']}")

    if not isinstance(env_config, Mapping):
        raise ExperimentFileError(f"experiment {name!r}: env_config must be a mapping, got {env_config!r}")
    agents = probe_agents(name, env, env_config)
    config.environment(env, env_config=env_config)
    if mapping is None:  # one policy per agent, named after it (the paper's setting)
        mapping = {a: a for a in agents}
    if not isinstance(mapping, Mapping):
        raise ExperimentFileError(
            f"experiment {name!r}: policy_mapping must be a mapping of agent ids or patterns to policies"
        )
    policies = list(policies) if policies is not None else sorted(set(mapping.values()))
    for key, named in (
        ("policy_overrides", overrides),
        ("policies_to_train", to_train or []),
        ("load_policies", load_policies or {}),
    ):
        if isinstance(named, str) or not hasattr(named, "__iter__"):
            raise ExperimentFileError(
                f"experiment {name!r}: {key} must be a list or mapping of policy ids, got {named!r}"
            )
        bad = set(named) - set(policies)
        if bad:
            raise ExperimentFileError(
                f"experiment {name!r}: {key} name unknown policies {sorted(bad)}; policies: {sorted(policies)}"
            )
    try:
        config.multi_agent(
            policies=policies,
            policy_mapping_fn=PolicyMapping(mapping),
            **({} if to_train is None else {"policies_to_train": list(to_train)}),
        )
        if overrides:
            config.rl_module(
                algorithm_config_overrides_per_module={pid: config.overrides(**o) for pid, o in overrides.items()}
            )
        config.update_from_dict(cfg)
        if config.callbacks_class is not None and config.callbacks_class.__name__ == "RLlibCallback":
            config.callbacks(EpisodeMetrics)
        if load_policies:
            config.callbacks(on_algorithm_init=LoadPolicies(load_policies))
        if delays:
            config = with_delays(config, **delays)
    except ExperimentFileError:
        raise
    except (ValueError, TypeError, FileNotFoundError) as e:
        raise ExperimentFileError(f"experiment {name!r}: {e}") from None
    return config
