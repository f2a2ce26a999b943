"""DAMA-DDPG (the paper's Algorithm 1) on RLlib's new API stack: config and algorithm.

DAMA-DDPG is MADDPG on delay-augmented observations: per policy a deterministic actor on its own
observation x_i and a critic Q_i over all agents' observations and actions, target networks, soft
updates, and a time-aligned joint replay buffer. Its ablations are per-policy switches:

=========  ======================  ====================
variant    ``centralized_critic``  delay aware
=========  ======================  ====================
DAMA       True                    True
MA         True                    False
DA         False                   True
DDPG       False                   False
=========  ======================  ====================

Delays and delay awareness come from :func:`rllib_damarl.with_delays` (``aware`` per policy), and
``centralized_critic`` (like every training field) can be overridden per policy through RLlib's
``config.rl_module(algorithm_config_overrides_per_module={...})``, so predators and prey can use
different variants in one run. ``critic_policies`` narrows what a centralized critic sees to the
agents of some policies (e.g. the predators' critic over the predators only, when the prey is
fixed); by default it sees every agent, as MADDPG's does. ``actor_loss_others`` picks the other
agents' actions in a centralized critic's actor loss: as replayed (MADDPG's reference code) or
their current policies' (e.g. maddpg-pytorch). Several agents may share a policy (RLlib's many-to-one
``policy_mapping_fn``): its actor and critic then learn from all its agents' rows.
"""

from __future__ import annotations

import functools
import logging
import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import ray
import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig, NotProvided
from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_RL_MODULE
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.execution.rollout_ops import synchronous_parallel_sample
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    ENV_RUNNER_RESULTS,
    ENV_RUNNER_SAMPLING_TIMER,
    LEARNER_RESULTS,
    LEARNER_UPDATE_TIMER,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    SYNCH_WORKER_WEIGHTS_TIMER,
    TIMERS,
)

from rllib_damarl.algorithms.dama_ddpg.joint_env_runner import JointEnvRunner
from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointReplayBuffer
from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_learner import DAMADDPGTorchLearner
from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import (
    DAMADDPGTorchRLModule,
    action_width,
    critic_view,
)
from rllib_damarl.delays.config import has_search_space
from rllib_damarl.integration import env_state
from rllib_damarl.integration.env_config import DelayedEnvConfig
from rllib_damarl.integration.env_factory import game_agents, make_env
from rllib_damarl.integration.multi_agent_config import SeededPoliciesConfig

REPLAY_BUFFER_SIZE = "replay_buffer_size"
NUM_JOINT_UPDATES_LIFETIME = "num_joint_updates_lifetime"
# Update rounds between the weights a fragment was sampled with and the learner's when it reached
# the buffer (the largest of an iteration): 0 in the serial loop, 1 with sample_during_update.
WEIGHTS_LAG = "weights_lag"


logger = logging.getLogger(__name__)

# The state components DAMA-DDPG adds to RLlib's (``get_state(not_components=[...])`` leaves any out).
COMPONENT_ENV_STEPS_NOT_TRAINED = "env_steps_not_trained"  # env steps sampled since the last update
COMPONENT_EXPLORATION_NOISE = "exploration_noise"  # each env runner's exploration noise generators
COMPONENT_EVAL_EXPLORATION_NOISE = "eval_exploration_noise"  # the same for the evaluation env runners
COMPONENT_JOINT_REPLAY_BUFFER = "joint_replay_buffer"  # the buffer's filled rows and sampling generator
COMPONENT_FRAGMENTS_IN_FLIGHT = "fragments_in_flight"  # sample_during_update: requested, not yet added

_SAMPLE_TAG = "damarl_sample"  # the async requests of sample_during_update
_WEIGHTS_TAG = "damarl_weights"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _setting_errors(c: Any) -> list[str]:
    """What is wrong with DAMA-DDPG's settings on ``c`` (a config, or one with a policy's overrides)."""
    errors = []

    def number(name, low=None, high=None, *, low_open=False, integer=False, optional=False):
        v = getattr(c, name)
        if optional and v is None:
            return
        ok = _is_int(v) if integer else _is_number(v)
        if ok and low is not None:
            ok = v > low if low_open else v >= low
        if ok and high is not None:
            ok = v <= high
        if not ok:
            kind = "a whole number" if integer else "a number"
            bounds = (f" {'>' if low_open else '>='} {low}" if low is not None else "") + (
                f" and <= {high}" if high is not None else ""
            )
            errors.append(f"{name} must be {kind}{bounds}, got {v!r}")

    for name in ("actor_lr", "critic_lr"):
        v = getattr(c, name)
        if isinstance(v, (list, tuple)):  # a schedule: [[timestep, value], ...] from timestep 0
            ok = len(v) > 0 and all(
                isinstance(p, (list, tuple))
                and len(p) == 2
                and _is_int(p[0])
                and p[0] >= 0
                and _is_number(p[1])
                and p[1] > 0
                for p in v
            )
            ok = ok and v[0][0] == 0 and all(a[0] < b[0] for a, b in zip(v, v[1:]))
            if not ok:
                errors.append(
                    f"{name} schedule must be [[timestep, lr], ...] starting at timestep 0, timesteps "
                    f"increasing, every lr > 0; got {v!r}"
                )
        elif not _is_number(v) or v <= 0:
            errors.append(f"{name} must be a positive number or a schedule, got {v!r}")
    if c.seed is not None and not _is_int(c.seed):
        errors.append(f"seed must be a whole number or None, got {c.seed!r}")
    number("gamma", 0, 1)
    number("tau", 0, 1, low_open=True)
    number("train_batch_size_per_learner", 1, integer=True)
    number("replay_buffer_capacity", 1, integer=True)
    number("env_steps_per_update", 1, integer=True)
    number("num_steps_sampled_before_learning_starts", 0, integer=True)
    number("exploration_initial_scale", 0)
    number("exploration_final_scale", 0)
    number("exploration_anneal_timesteps", 0, integer=True)
    number("gumbel_tau", 0, low_open=True)  # the Gumbel-softmax divides by it
    number("actor_regularization", 0)
    number("grad_clip", 0, low_open=True, optional=True)
    number("target_action_noise", 0)
    number("target_action_noise_clip", 0, low_open=True)
    if c.grad_clip_by not in ("value", "norm", "global_norm"):
        errors.append(f"grad_clip_by must be 'value', 'norm' or 'global_norm', got {c.grad_clip_by!r}")
    for name in (
        "centralized_critic",
        "twin_q",
        "store_buffer_in_checkpoints",
        "store_envs_in_checkpoints",
        "batched_env_step",
    ):
        if not isinstance(getattr(c, name), (bool, np.bool_)):
            errors.append(f"{name} must be True or False, got {getattr(c, name)!r}")
    if c.sample_during_update is not None and not isinstance(c.sample_during_update, (bool, np.bool_)):
        errors.append(f"sample_during_update must be True, False or None, got {c.sample_during_update!r}")
    v = c.critic_policies
    if v is not None and (not isinstance(v, (list, tuple)) or not v or not all(isinstance(p, str) for p in v)):
        errors.append(f"critic_policies must be a non-empty list of policy ids or None, got {v!r}")
    elif v is not None and c.policies and set(v) - set(c.policies):
        errors.append(
            f"critic_policies names unknown policies {sorted(set(v) - set(c.policies))}; "
            f"policies: {sorted(map(str, c.policies))}"
        )
    if c.actor_loss_others not in ("replay", "policy"):
        errors.append(f"actor_loss_others must be 'replay' or 'policy', got {c.actor_loss_others!r}")
    for name in ("actor_hiddens", "critic_hiddens"):
        v = getattr(c, name)
        if not isinstance(v, (list, tuple)) or not all(_is_int(n) and n > 0 for n in v):
            errors.append(f"{name} must be a list of positive layer sizes, got {v!r}")
    return errors


class DAMADDPGConfig(SeededPoliciesConfig, AlgorithmConfig):
    """Builder for :class:`DAMADDPG`. Defaults are the paper's preset (its code's MADDPG settings),
    sampled by one remote env runner while the learner updates (``num_env_runners=0``: the paper's
    serial loop, as every campaign preset runs it).

    Example::

        config = (
            DAMADDPGConfig()
            .environment("damarl/mpe_spread")
            .multi_agent(policies=["agent_0", "agent_1", "agent_2"],
                         policy_mapping_fn=lambda aid, *a, **kw: aid)
        )
        config = with_delays(config, action_delay=1)      # DAMA; aware=False for MA
        algo = config.build_algo()
    """

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or DAMADDPG)
        # The paper's preset.
        self.actor_lr = 0.01
        self.critic_lr = 0.01
        self.lr = None  # per-optimizer learning rates above
        self.gamma = 0.95  # the paper's code (its table says 0.99)
        self.tau = 0.01
        self.replay_buffer_capacity = 1_000_000
        self.train_batch_size_per_learner = 1024
        self.env_steps_per_update = 100  # one update of every policy per 100 env steps
        self.num_steps_sampled_before_learning_starts = 1024  # uniform random actions until then
        self.actor_hiddens = [64, 64]
        self.critic_hiddens = [64, 64]
        self.exploration_initial_scale = 0.2
        self.exploration_final_scale = 0.0
        self.exploration_anneal_timesteps = 625_000  # to 0 over 25,000 episodes of 25 steps (our Fig. 4/5 budget)
        self.gumbel_tau = 1.0
        self.actor_regularization = 1e-3  # on the actor's pre-activations
        self.grad_clip = 0.5
        self.grad_clip_by = "global_norm"
        self.centralized_critic = True
        self.critic_policies = None  # a centralized critic's view: None = every agent (MADDPG)
        self.actor_loss_others = "replay"  # the others' actions in the actor loss (openai/maddpg)
        # TD3's additions (MATD3), off in the paper's preset.
        self.twin_q = False
        self.target_action_noise = 0.0
        self.target_action_noise_clip = 0.5
        self.store_buffer_in_checkpoints = False
        self.store_envs_in_checkpoints = False
        self.sample_during_update = None  # None: whenever there is a remote env runner; False: the serial loop
        self.batched_env_step = True  # the lean runner steps all its sub-envs in one call where it can
        self.torch_num_threads = 1  # per process (env runners, learners); the MLPs are small
        # Sampling: the module emits env-unit actions (inside the bounds), as does random warm-up.
        self.normalize_actions = False
        self.clip_actions = True
        self.rollout_fragment_length = 25
        self.num_env_runners = 1  # samples on a second core while the learner updates (sample_during_update)
        self.num_envs_per_env_runner = 4
        # The lean sampling path (joint transitions as arrays); RLlib's MultiAgentEnvRunner is the
        # standard one: config.env_runners(env_runner_cls=MultiAgentEnvRunner).
        self.env_runner_cls = JointEnvRunner
        self.min_time_s_per_iteration = 0
        self.min_sample_timesteps_per_iteration = 2500

    @override(AlgorithmConfig)
    def training(
        self,
        *,
        actor_lr: float = NotProvided,
        critic_lr: float = NotProvided,
        tau: float = NotProvided,
        replay_buffer_capacity: int = NotProvided,
        env_steps_per_update: int = NotProvided,
        num_steps_sampled_before_learning_starts: int = NotProvided,
        actor_hiddens: list[int] = NotProvided,
        critic_hiddens: list[int] = NotProvided,
        exploration_initial_scale: float = NotProvided,
        exploration_final_scale: float = NotProvided,
        exploration_anneal_timesteps: int = NotProvided,
        gumbel_tau: float = NotProvided,
        actor_regularization: float = NotProvided,
        centralized_critic: bool = NotProvided,
        critic_policies: list[str] | None = NotProvided,
        actor_loss_others: str = NotProvided,
        twin_q: bool = NotProvided,
        target_action_noise: float = NotProvided,
        target_action_noise_clip: float = NotProvided,
        store_buffer_in_checkpoints: bool = NotProvided,
        store_envs_in_checkpoints: bool = NotProvided,
        sample_during_update: bool | None = NotProvided,
        batched_env_step: bool = NotProvided,
        **kwargs,
    ) -> DAMADDPGConfig:
        """DAMA-DDPG's training settings (plus AlgorithmConfig's: gamma, grad_clip,
        train_batch_size_per_learner, ...).

        Args:
            actor_lr, critic_lr: Adam learning rates (or schedules).
            tau: soft target update rate, applied after every update.
            replay_buffer_capacity: env steps kept in the joint replay buffer.
            env_steps_per_update: sampled env steps per joint update of every policy.
            num_steps_sampled_before_learning_starts: env steps of uniform random actions first.
            actor_hiddens, critic_hiddens: MLP layer sizes (the paper: [64, 64]; also [128, 128]).
            exploration_initial_scale, exploration_final_scale, exploration_anneal_timesteps:
                Gaussian noise std, as a fraction of half the action range, annealed linearly.
            gumbel_tau: Gumbel-softmax temperature (Discrete actions).
            actor_regularization: weight of mean(pre-activation^2) in the actor loss.
            centralized_critic: the critic sees all agents (MADDPG) or only its own (DDPG).
            critic_policies: what a centralized critic sees: the observations and actions of the
                agents of these policies, its own agent first, then the others in game order (None,
                the default: every agent). The critic's own agent is always in it. A decentralized
                critic ignores it (it sees its own agent only).
            actor_loss_others: the other agents' actions in a centralized critic's actor loss,
                ``Q_p(x, a_1..mu_p(x_j)..a_N)``: ``"replay"`` (the default, as MADDPG's reference
                code): as stored in the replayed batch (the behaviour actions, exploration noise
                included); ``"policy"``: each other agent's current policy's greedy action
                ``mu_l(x_l)`` (as e.g. maddpg-pytorch), no gradient through it. Either way the
                gradient flows through the own action only. A decentralized critic ignores it.
            twin_q: clipped double-Q learning (TD3; MATD3 with a centralized critic): two critics per
                policy, the targets take the smaller of the two target critics, the actor ascends the
                first. Off in the paper's preset.
            target_action_noise, target_action_noise_clip: target policy smoothing (TD3): Gaussian
                noise of this std, clipped to +-clip (both fractions of half the action range), on
                every agent's target action a' (Box actions only). 0 (the preset) turns it off.
            store_buffer_in_checkpoints: include the replay buffer (and its sampling generator) in
                checkpoints.
            store_envs_in_checkpoints: include the env runners' (training and evaluation) sampling
                state in checkpoints: their sub-envs as they stand (pickled: the world mid-episode, the
                delay queues, every random generator) and the sampling loop's view of them. With both
                options a restored run continues bit for bit where the saved one stood (the lean
                sampling path only; the sub-envs must pickle). ``get_state(not_components=[
                COMPONENT_JOINT_REPLAY_BUFFER, COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS])``
                leaves any of them out of one checkpoint.
            sample_during_update: sample the next rollout fragments while the learner updates (on
                two cores, or more, both run at once), instead of after it. True needs at least one
                remote env runner; None (the default) is True with one (``num_env_runners=1``, the
                default) and the serial loop without; False is the serial loop. The requests of
                iteration i go out before its updates and are collected at the start of iteration
                i + 1, so a fragment is sampled with the weights of the update round before the one
                it runs beside: **one update round old** when it reaches the buffer (the serial
                loop's are current), where a round is the joint updates of one iteration
                (``env_steps_per_update`` env steps each, counted exactly as in the serial loop).
                Exceptions: 0 for the fragment after a round without updates (warm-up) and for a
                restarted runner's first; more than one only after a runner missed
                ``sample_timeout_s`` (logged, and the iteration's ``weights_lag`` is the largest).
                The serial loop is the paper's; every campaign preset keeps it
                (``num_env_runners: 0``) so that its committed runs reproduce. Checkpoints hold the
                fragment in flight (collected first), so a restored run continues as the saved one
                would have.
            batched_env_step: the lean runner (``JointEnvRunner``) steps all of its sub-envs with
                one call where it can: delayed MPE tasks with whole-step action delays (constant or
                random, drawn per episode or per step) and no observation delays (``JointEnvRunner.batched_unsupported``
                says why not elsewhere); bit-identical to stepping them one by one, which False forces.
        """
        super().training(**kwargs)
        for name, value in dict(
            actor_lr=actor_lr,
            critic_lr=critic_lr,
            tau=tau,
            replay_buffer_capacity=replay_buffer_capacity,
            env_steps_per_update=env_steps_per_update,
            num_steps_sampled_before_learning_starts=num_steps_sampled_before_learning_starts,
            actor_hiddens=actor_hiddens,
            critic_hiddens=critic_hiddens,
            exploration_initial_scale=exploration_initial_scale,
            exploration_final_scale=exploration_final_scale,
            exploration_anneal_timesteps=exploration_anneal_timesteps,
            gumbel_tau=gumbel_tau,
            actor_regularization=actor_regularization,
            centralized_critic=centralized_critic,
            critic_policies=critic_policies,
            actor_loss_others=actor_loss_others,
            twin_q=twin_q,
            target_action_noise=target_action_noise,
            target_action_noise_clip=target_action_noise_clip,
            store_buffer_in_checkpoints=store_buffer_in_checkpoints,
            store_envs_in_checkpoints=store_envs_in_checkpoints,
            sample_during_update=sample_during_update,
            batched_env_step=batched_env_step,
        ).items():
            if value is not NotProvided:
                setattr(self, name, value)
        return self

    @property
    def samples_during_update(self) -> bool:
        """Whether training samples the next fragments while the learner updates: ``sample_during_update``,
        or where that is None (the default) whenever there is a remote env runner."""
        if self.sample_during_update is None:
            return bool(self.num_env_runners) and not self.in_evaluation
        return bool(self.sample_during_update)

    # -- the game: agents and their policies ----------------------------------------------------
    def agents_of_policy(self) -> dict[str, list]:
        out: dict[str, list] = {pid: [] for pid in sorted(self.policies)}
        for aid, pid in self.game_agents():
            out[pid].append(aid)
        return out

    @override(AlgorithmConfig)
    def validate(self) -> None:
        super().validate()
        errors = []
        if not self.enable_rl_module_and_learner or not self.enable_env_runner_and_connector_v2:
            errors.append("DAMA-DDPG runs on the new API stack only")
        errors += _setting_errors(self)
        if not errors and self.replay_buffer_capacity < self.train_batch_size_per_learner:
            errors.append(
                f"replay_buffer_capacity ({self.replay_buffer_capacity}) is smaller than the batch "
                f"size ({self.train_batch_size_per_learner})"
            )
        if self.minibatch_size is not None and self.minibatch_size != self.train_batch_size_per_learner:
            errors.append(
                "minibatch_size: DAMA-DDPG updates on whole joint batches (per-module shuffling "
                "would break their time alignment); leave it unset"
            )
        if self.num_learners > 1:
            errors.append("num_learners > 1 is not supported yet (one local or remote learner)")
        for name in ("num_env_runners", "evaluation_num_env_runners"):  # RLlib lets -1 and 1.5 through to its actors
            v = getattr(self, name)
            if not _is_int(v) or v < 0:
                errors.append(f"{name} must be a whole number >= 0, got {v!r}")
        on = isinstance(self.sample_during_update, (bool, np.bool_)) and self.sample_during_update
        if on and not self.num_env_runners and not self.in_evaluation:
            errors.append(
                "sample_during_update needs at least one remote env runner to sample while the learner "
                "updates: config.env_runners(num_env_runners=1) (or more)"
            )
        if self.store_envs_in_checkpoints and not (
            isinstance(self.env_runner_cls, type) and issubclass(self.env_runner_cls, JointEnvRunner)
        ):
            errors.append(
                f"store_envs_in_checkpoints needs the lean sampling path (env_runner_cls JointEnvRunner, "
                f"the default), got env_runner_cls={self.env_runner_cls!r}"
            )
        overrides = self.algorithm_config_overrides_per_module or {}
        if self.policies and overrides:
            unknown = sorted(map(str, set(overrides) - set(self.policies)))
            if unknown:
                errors.append(
                    f"algorithm_config_overrides_per_module names unknown policies {unknown}; "
                    f"policies: {sorted(map(str, self.policies))}"
                )
        for pid, values in overrides.items():
            with_overrides = self.copy(copy_frozen=False).update_from_dict(dict(values))
            errors += [f"policy {pid!r}: {e}" for e in _setting_errors(with_overrides)]
        if errors:
            raise ValueError("DAMADDPGConfig: " + "; ".join(errors))
        if self.env is not None and self.policies:
            self._validate_game()

    def _validate_game(self) -> None:
        if not self.is_multi_agent:
            raise ValueError(
                "DAMADDPGConfig: DAMA-DDPG is multi-agent: give config.multi_agent(policies=..., "
                "policy_mapping_fn=...), e.g. one policy per agent"
            )
        game = self.game_agents()
        for aid, space in game_agents(self.env, self.env_config):
            if not isinstance(space, (gym.spaces.Box, gym.spaces.Discrete)):
                raise ValueError(
                    f"DAMADDPGConfig: agent {aid!r} has action space {space!r}; DAMA-DDPG's actors "
                    "emit Box (continuous) or Discrete actions (flatten others, e.g. MultiDiscrete "
                    "into one Discrete)"
                )
        unused = set(self.policies) - {pid for _, pid in game}
        if unused:
            raise ValueError(
                f"DAMADDPGConfig: policies {sorted(unused)} have no agents in the env; every policy "
                "needs at least one agent"
            )
        spec = DelayedEnvConfig.of(self)
        if spec is not None:  # re-check the delays (Tune may have sampled them) per policy
            if not has_search_space(spec.to_env_config()):
                base = make_env(spec.env, spec.env_config)
                try:
                    delays = spec.delays.with_dt(getattr(base, "dt", None))
                    delays.resolve([a for a, _ in game], {a: base.get_action_space(a) for a, _ in game}, dict(game))
                finally:
                    base.close()

    # -- RLlib hooks ----------------------------------------------------------------------------
    @override(AlgorithmConfig)
    def get_default_rl_module_spec(self) -> RLModuleSpec:
        return RLModuleSpec(module_class=DAMADDPGTorchRLModule)

    @override(AlgorithmConfig)
    def get_default_learner_class(self):
        return DAMADDPGTorchLearner

    @override(AlgorithmConfig)
    def get_multi_rl_module_spec(self, **kwargs):
        """Each module's model_config gets its (per-policy) network and exploration settings and, on the
        learner, the game's agents and its critic's input size (computed from the connector-transformed,
        i.e. delay-augmented, spaces)."""
        spec = super().get_multi_rl_module_spec(**kwargs)
        specs = spec.rl_module_specs
        for stream, (pid, s) in enumerate(sorted(specs.items(), key=lambda item: str(item[0]))):
            c = self.get_config_for_module(pid)
            s.model_config = dict(
                s.model_config or {},
                actor_hiddens=list(c.actor_hiddens),
                critic_hiddens=list(c.critic_hiddens),
                gumbel_tau=c.gumbel_tau,
                exploration_initial_scale=c.exploration_initial_scale,
                exploration_final_scale=c.exploration_final_scale,
                exploration_anneal_timesteps=c.exploration_anneal_timesteps,
                torch_num_threads=c.torch_num_threads,
                noise_stream=stream,
                twin_q=c.twin_q,
                target_action_noise=c.target_action_noise,
                target_action_noise_clip=c.target_action_noise_clip,
            )
        if kwargs.get("inference_only") or any(s.observation_space is None for s in specs.values()):
            return spec
        game = self.game_agents()
        slots = {pid: 0 for pid in specs}
        game_rows = []
        for aid, pid in game:
            game_rows.append([aid, pid, slots[pid]])
            slots[pid] += 1
        obs_w = {pid: int(s.observation_space.shape[0]) for pid, s in specs.items()}
        act_w = {pid: action_width(s.action_space) for pid, s in specs.items()}
        for pid, s in specs.items():
            c = self.get_config_for_module(pid)
            s.model_config["game_agents"] = game_rows
            # every agent j of the policy gets the same width: its own agent plus the others in view
            seen = critic_view(pid, c)
            s.model_config["critic_input_dim"] = (
                sum(obs_w[q] + act_w[q] for _, q in game if seen is None or q in seen)
                if c.centralized_critic
                else obs_w[pid] + act_w[pid]
            )
        return spec


class _Fragment(NamedTuple):
    """What env runners sampled for one request: their episodes (or joint samples), their metrics,
    and the update round of the weights they sampled with."""

    episodes: list
    env_runner_results: list
    weights_version: int


def _sample_fragment(runner, random_actions: bool) -> tuple[list, list, int]:
    """On a remote env runner: its next fragment, as a :class:`_Fragment`'s fields."""
    episodes = runner.sample(random_actions=True) if random_actions else runner.sample()
    return episodes, [runner.get_metrics()], getattr(runner, "damarl_weights_version", 0)


def _receive_weights(runner, rl_module: dict, version: int) -> None:
    """On a remote env runner: the learner's weights after update round ``version``."""
    runner.set_state({COMPONENT_RL_MODULE: rl_module})
    runner.damarl_weights_version = version


def _warn_if_skipped(group, sent: int, what: str) -> None:
    """RLlib sends no request to a runner that still has one of that tag in flight: say so."""
    healthy = group.num_healthy_remote_env_runners()
    if sent < healthy:
        logger.warning(
            f"DAMA-DDPG: {healthy - sent} of {healthy} env runner(s) still busy with the last request; "
            f"{what} skipped for them this iteration (their fragments will be more than one update round old)"
        )


def _env_error(e: RuntimeError) -> RuntimeError:
    """RLlib's env runner raises a bare RuntimeError from the env's error: one that says so."""
    cause = e.__cause__
    if e.args or cause is None:
        return e
    return RuntimeError(f"the env failed: {type(cause).__name__}: {cause}")


def _exploration_stream_states(runner) -> tuple[int, dict]:
    """(the env runner's index, its modules' exploration noise generator states)."""
    module = runner.module
    return runner.worker_index, {
        mid: module[mid].noise_rng.get_state().numpy() for mid in module.keys() if hasattr(module[mid], "noise_rng")
    }


def _set_weights_version(runner, version: int) -> None:
    """A restored env runner holds the weights of update round ``version`` (RLlib syncs them)."""
    runner.damarl_weights_version = version


def _set_exploration_stream_states(runner, streams: dict) -> bool:
    """Restores the env runner's saved streams; whether it had any."""
    for mid, state in streams.get(runner.worker_index, {}).items():
        if mid in runner.module.keys():
            runner.module[mid].noise_rng.set_state(torch.as_tensor(np.asarray(state), dtype=torch.uint8))
    return runner.worker_index in streams


class DAMADDPG(Algorithm):
    """DAMA-DDPG: sample (uniform random actions during warm-up) -> joint replay -> one joint
    update of every policy per ``env_steps_per_update`` sampled env steps -> weight sync."""

    @classmethod
    @override(Algorithm)
    def get_default_config(cls) -> DAMADDPGConfig:
        return DAMADDPGConfig()

    @classmethod
    @override(Algorithm)
    def _should_create_evaluation_env_runners(cls, eval_config) -> bool:
        """Always. RLlib creates evaluation EnvRunners only for an ``evaluation_interval`` or remote
        evaluation runners; otherwise ``evaluate()`` samples on the *training* EnvRunner with the
        training settings (exploring, cutting short its episodes), ignoring ``evaluation_config``."""
        return True

    @override(Algorithm)
    def setup(self, config) -> None:
        super().setup(config)
        self.replay_buffer = JointReplayBuffer(
            self.config.replay_buffer_capacity, self.config.agents_of_policy(), seed=self.config.seed
        )
        self._env_steps_not_trained = 0  # sampled env steps not yet paid for by an update
        self._weights_version = 0  # update rounds so far (the version env runners sample with)
        self._arrived: list[_Fragment] = []  # fragments a checkpoint held, added next iteration
        self._refilling = False  # restored without the buffer: warm up again until it is refilled

    def _warming_up(self, sampled: int) -> bool:
        """Uniform random actions and no updates: until ``num_steps_sampled_before_learning_starts``
        env steps were sampled, and after a restore without the buffer until it holds that many."""
        start = self.config.num_steps_sampled_before_learning_starts
        if self._refilling and len(self.replay_buffer) >= start:
            self._refilling = False
        return sampled < start or self._refilling

    @override(Algorithm)
    def training_step(self) -> None:
        """Serial (the paper's loop): sample, add, update, sync. With ``sample_during_update``:
        collect the fragments requested in the last iteration, add, request the next ones, update
        while they are sampled, push the weights (queued on each runner behind its request)."""
        cfg = self.config
        if not cfg.samples_during_update:
            fragments = self._in_flight_fragments() or self._sample(self._warming_up(self._sampled()))
            n_updates = self._add(fragments)
            if n_updates:
                self._update(n_updates)
                self._sync_weights()
            return
        if not self._arrived and not self.env_runner_group.num_in_flight_async_reqs(tag=_SAMPLE_TAG):
            self._request(self._warming_up(self._sampled()))  # the first iteration (or after a restore)
        n_updates = self._add(self._in_flight_fragments())
        self._request(self._warming_up(self._sampled()))
        if n_updates:
            self._update(n_updates)
            self._push_weights()

    def _sampled(self) -> int:
        return self.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0)

    def _sample(self, random_actions: bool) -> list[_Fragment]:
        """One fragment per env runner, sampled now (the serial loop)."""
        with self.metrics.log_time((TIMERS, ENV_RUNNER_SAMPLING_TIMER)):
            try:
                episodes, env_runner_results = synchronous_parallel_sample(
                    worker_set=self.env_runner_group,
                    concat=True,
                    sample_timeout_s=self.config.sample_timeout_s,
                    random_actions=random_actions,
                    _uses_new_env_runners=True,
                    _return_metrics=True,
                )
            except RuntimeError as e:  # RLlib's env runner raises a bare RuntimeError from the env's error
                raise _env_error(e) from e.__cause__
        return [_Fragment(episodes, env_runner_results, self._weights_version)]

    def _request(self, random_actions: bool) -> None:
        """Asks every remote env runner for its next fragment, without waiting (collected by
        :meth:`_in_flight_fragments`)."""
        sent = self.env_runner_group.foreach_env_runner_async(
            _sample_fragment, tag=_SAMPLE_TAG, kwargs=dict(random_actions=random_actions)
        )
        _warn_if_skipped(self.env_runner_group, sent, "fragment requests")

    def _in_flight_fragments(self) -> list[_Fragment]:
        """The fragments requested and not yet added, in env runner order: those a checkpoint held,
        else every one in flight (waited for)."""
        if self._arrived:
            arrived, self._arrived = self._arrived, []
            return arrived
        if not self.env_runner_group.num_in_flight_async_reqs(tag=_SAMPLE_TAG):
            return []
        got = []
        with self.metrics.log_time((TIMERS, ENV_RUNNER_SAMPLING_TIMER)):
            while self.env_runner_group.num_in_flight_async_reqs(tag=_SAMPLE_TAG):
                try:
                    ready = self.env_runner_group.fetch_ready_async_reqs(
                        tags=_SAMPLE_TAG, timeout_seconds=self.config.sample_timeout_s
                    )
                except RuntimeError as e:
                    raise _env_error(e) from e.__cause__
                if not ready and self.env_runner_group.num_in_flight_async_reqs(tag=_SAMPLE_TAG):
                    logger.warning(
                        f"DAMA-DDPG: no fragment arrived in sample_timeout_s={self.config.sample_timeout_s}; "
                        "going on with those that did (the others are collected next iteration)"
                    )
                    break
                got += ready
        return [_Fragment(*fragment) for _, fragment in sorted(got, key=lambda item: item[0])]

    def _add(self, fragments: list[_Fragment]) -> int:
        """Adds the fragments to the joint buffer and logs their metrics; the number of joint
        updates they pay for (one per ``env_steps_per_update`` env steps, after warm-up)."""
        cfg = self.config
        added = 0
        for f in fragments:
            self.metrics.aggregate(f.env_runner_results, key=ENV_RUNNER_RESULTS)
            added += self.replay_buffer.add(f.episodes)
        if fragments:  # the stalest fragment's lag
            lag = max(self._weights_version - f.weights_version for f in fragments)
            self.metrics.log_value(WEIGHTS_LAG, lag, reduce="max", window=1)
        self.metrics.log_value(REPLAY_BUFFER_SIZE, len(self.replay_buffer), reduce="max", window=1)
        if self._warming_up(self._sampled()) or len(self.replay_buffer) < cfg.total_train_batch_size:
            return 0
        self._env_steps_not_trained += added
        n_updates, self._env_steps_not_trained = divmod(self._env_steps_not_trained, cfg.env_steps_per_update)
        return n_updates

    def _update(self, n_updates: int) -> None:
        """``n_updates`` joint updates of every policy, on batches drawn from the joint buffer."""
        cfg = self.config
        timesteps = {
            NUM_ENV_STEPS_SAMPLED_LIFETIME: self._sampled(),
            NUM_AGENT_STEPS_SAMPLED_LIFETIME: self.metrics.peek(
                (ENV_RUNNER_RESULTS, NUM_AGENT_STEPS_SAMPLED_LIFETIME), default={}
            ),
        }
        with self.metrics.log_time((TIMERS, LEARNER_UPDATE_TIMER)):
            batches = [self.replay_buffer.sample_columns(cfg.total_train_batch_size) for _ in range(n_updates)]
            self.metrics.aggregate(self.update_learners(batches, timesteps), key=LEARNER_RESULTS)
        self.metrics.log_value(NUM_JOINT_UPDATES_LIFETIME, n_updates, reduce="lifetime_sum")
        self._weights_version += 1

    def _sync_weights(self) -> None:
        """Sets every env runner's weights to the learner's (the serial loop; RLlib's sync)."""
        with self.metrics.log_time((TIMERS, SYNCH_WORKER_WEIGHTS_TIMER)):
            self.env_runner_group.sync_weights(
                from_worker_or_learner_group=self.learner_group,
                policies=list(self.config.policies),
                inference_only=True,
            )

    def _push_weights(self) -> None:
        """Sends the learner's weights to every remote env runner without waiting: each runner
        takes them after the fragment it is sampling. The previous push has run by then (it was
        queued before that fragment), and is collected first. The local env runner (what
        ``algo.get_module`` reads) gets them at once."""
        with self.metrics.log_time((TIMERS, SYNCH_WORKER_WEIGHTS_TIMER)):
            timeout = self.config.sample_timeout_s
            self.env_runner_group.fetch_ready_async_reqs(tags=_WEIGHTS_TAG, timeout_seconds=timeout)
            weights = self._learner_weights()
            sent = self.env_runner_group.foreach_env_runner_async(
                _receive_weights,
                tag=_WEIGHTS_TAG,
                kwargs=dict(rl_module=ray.put(weights), version=self._weights_version),
            )
            _warn_if_skipped(self.env_runner_group, sent, "weight pushes")
            local = self.env_runner
            if local is not None and local.module is not None:
                _receive_weights(local, weights, self._weights_version)

    def _learner_weights(self) -> dict:
        """policy -> the learner's inference-only module state (what env runners sample with)."""
        return self.learner_group.get_state(
            components=[f"{COMPONENT_LEARNER}/{COMPONENT_RL_MODULE}/{p}" for p in self.config.policies],
            inference_only=True,
        )[COMPONENT_LEARNER][COMPONENT_RL_MODULE]

    @override(Algorithm)
    def restore_env_runners(self, env_runner_group) -> list[int]:
        """RLlib's (restarted runners get the local env runner's state: the weights last pushed),
        and when sampling during updates the update round of those weights."""
        restored = super().restore_env_runners(env_runner_group)
        if restored and self.config.samples_during_update and env_runner_group is self.env_runner_group:
            env_runner_group.foreach_env_runner(
                functools.partial(_set_weights_version, version=self._weights_version),
                remote_worker_ids=restored,
                local_env_runner=False,
            )
        return restored

    def update_learners(self, batches: list[dict], timesteps: dict) -> list[dict]:
        """One joint update per batch (in one call of the learner's ``joint_update``, local or
        remote); returns each learner's reduced metrics."""
        results = self.learner_group.foreach_learner(lambda learner: learner.joint_update(batches, timesteps=timesteps))
        out = []
        for r in results:
            if not r.ok:
                raise r.get()
            out.append(r.get())
        return out

    # The joint buffer (optionally, with its sampling generator) and the update cadence travel with
    # checkpoints; RLlib's own state holds the weights, target nets, optimizers, counters, schedules,
    # and (through the modules' get_state) the exploration and learner noise generators; optionally,
    # the training and evaluation env runners' sub-envs (JointEnvRunner.get_sampling_state). RLlib's ``not_components``
    # leaves out any of these keys.
    @override(Algorithm)
    def get_state(self, components=None, *, not_components=None, **kwargs):
        state = super().get_state(components, not_components=not_components, **kwargs)

        def wanted(key: str) -> bool:
            return self._check_component(key, components, not_components)

        if wanted(COMPONENT_ENV_STEPS_NOT_TRAINED):
            state[COMPONENT_ENV_STEPS_NOT_TRAINED] = self._env_steps_not_trained
        if wanted(COMPONENT_FRAGMENTS_IN_FLIGHT):  # collected first: the runners' states below follow them
            self._arrived = self._in_flight_fragments()
            state[COMPONENT_FRAGMENTS_IN_FLIGHT] = {"version": self._weights_version, "fragments": list(self._arrived)}
        for key, (group, _) in self._noise_groups().items():
            if wanted(key):
                state[key] = dict(group.foreach_env_runner(_exploration_stream_states))
        if self.config.store_buffer_in_checkpoints and wanted(COMPONENT_JOINT_REPLAY_BUFFER):
            state[COMPONENT_JOINT_REPLAY_BUFFER] = self.replay_buffer.get_state()
        if self.config.store_envs_in_checkpoints:
            state.update(env_state.sampling_states(self, wanted))
        return state

    def _noise_groups(self) -> dict:
        """State key -> (the env runner group whose exploration noise streams it holds, its name): the
        evaluation runners' explore where ``evaluation_config`` leaves ``explore`` on, RLlib's default."""
        return env_state.runner_groups(self, COMPONENT_EXPLORATION_NOISE, COMPONENT_EVAL_EXPLORATION_NOISE)

    @override(Algorithm)
    def set_state(self, state) -> None:
        super().set_state(state)
        self._env_steps_not_trained = state.get(COMPONENT_ENV_STEPS_NOT_TRAINED, self._env_steps_not_trained)
        if COMPONENT_FRAGMENTS_IN_FLIGHT in state:
            self._in_flight_fragments()  # requested before the restore: superseded by the saved ones
            self._weights_version = state[COMPONENT_FRAGMENTS_IN_FLIGHT]["version"]
            self._arrived = [_Fragment(*f) for f in state[COMPONENT_FRAGMENTS_IN_FLIGHT]["fragments"]]
            self.env_runner_group.foreach_env_runner(
                functools.partial(_set_weights_version, version=self._weights_version), local_env_runner=False
            )
        for key, (group, which) in self._noise_groups().items():
            if key not in state:
                continue
            found = group.foreach_env_runner(functools.partial(_set_exploration_stream_states, streams=state[key]))
            if not all(found):
                logger.warning(
                    f"DAMA-DDPG restored into more {which} than it saved: runners without a saved "
                    "exploration noise stream start theirs from their seed"
                )
        env_state.set_sampling_states(self, state, "DAMA-DDPG")
        if COMPONENT_JOINT_REPLAY_BUFFER in state:
            self.replay_buffer.set_state(state[COMPONENT_JOINT_REPLAY_BUFFER])
        elif (
            COMPONENT_ENV_STEPS_NOT_TRAINED in state
            and len(self.replay_buffer) == 0
            and self.metrics.peek((ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME), default=0) > 0
        ):
            self._refilling = True
            logger.warning(
                "DAMA-DDPG restored without its replay buffer (training(store_buffer_in_checkpoints=True) "
                "keeps it): warming up again with uniform random actions until the buffer holds "
                f"num_steps_sampled_before_learning_starts={self.config.num_steps_sampled_before_learning_starts} "
                "env steps, then training resumes"
            )
