"""DAMA-PPO on RLlib's new API stack: config and algorithm.

DAMA-PPO is RLlib's PPO with a centralized value function (MAPPO's centralized training) on
delay-augmented observations: per policy a stochastic actor on its own observation x_i and a value
function over all agents' observations at the same env step, the row's own agent first. Its
ablations are per-policy switches, as DAMA-DDPG's:

=========  ======================  ====================
variant    ``centralized_critic``  delay aware
=========  ======================  ====================
DAMA-PPO   True                    True
MA-PPO     True                    False
DA-PPO     False                   True
PPO        False                   False
=========  ======================  ====================

Delays and delay awareness come from :func:`rllib_damarl.with_delays` (``aware`` per policy);
``centralized_critic`` (like every training field) can be overridden per policy through
``config.rl_module(algorithm_config_overrides_per_module={...})``. With ``centralized_critic=False``
a policy is RLlib's PPO unchanged: the same RLModule code, the same losses, the same learner
connector pipeline (no piece is inserted when no policy is centralized), so for the same seed the
weights are RLlib PPO's bit for bit. Everything else (GAE, minibatches, epochs, KL, the training
step) is RLlib's PPO: ``DAMAPPO`` subclasses ``PPO`` and changes only its default config. Sampling is
RLlib's ``MultiAgentEnvRunner`` with each episode converted to numpy once
(:class:`~rllib_damarl.algorithms.dama_ppo.env_runner.DAMAPPOEnvRunner`, the same episodes).
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig, NotProvided
from ray.rllib.algorithms.ppo import PPO, PPOConfig
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.utils.annotations import override
from ray.util.debug import log_once

from rllib_damarl.algorithms.dama_ppo.env_runner import DAMAPPOEnvRunner
from rllib_damarl.algorithms.dama_ppo.joint_observations import joint_obs_dim
from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_learner import DAMAPPOTorchLearner
from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_rl_module import (
    CENTRALIZED_CRITIC,
    JOINT_OBS_DIM,
    JOINT_OBS_LAYOUT,
    DAMAPPOTorchRLModule,
)
from rllib_damarl.integration import env_state
from rllib_damarl.integration.multi_agent_config import SeededPoliciesConfig

logger = logging.getLogger(__name__)

COMPONENT_LEARNER_RNG = "learner_rng"  # the learner process's global random generators (minibatch shuffling)


def _as_dict(model_config: Any) -> dict:
    if dataclasses.is_dataclass(model_config):
        return dataclasses.asdict(model_config)
    return dict(model_config or {})


def _is_bool(v: Any) -> bool:
    return isinstance(v, (bool, np.bool_))


class DAMAPPOConfig(SeededPoliciesConfig, PPOConfig):
    """Builder for :class:`DAMAPPO`. Defaults are RLlib PPO's, plus ``centralized_critic=True``.

    Example::

        config = (
            DAMAPPOConfig()
            .environment("damarl/mpe_spread")
            .multi_agent(policies=["agent_0", "agent_1", "agent_2"],
                         policy_mapping_fn=lambda aid, *a, **kw: aid)
        )
        config = with_delays(config, action_delay=1)      # DAMA-PPO; aware=False for MA-PPO
        algo = config.build_algo()
    """

    def __init__(self, algo_class=None):
        super().__init__(algo_class=algo_class or DAMAPPO)
        self.centralized_critic = True
        self.store_envs_in_checkpoints = False

    @override(PPOConfig)
    def training(
        self,
        *,
        centralized_critic: bool = NotProvided,
        store_envs_in_checkpoints: bool = NotProvided,
        **kwargs,
    ) -> DAMAPPOConfig:
        """DAMA-PPO's training settings (plus PPOConfig's: lr, gamma, lambda_, clip_param,
        num_epochs, minibatch_size, entropy_coeff, vf_loss_coeff, vf_clip_param, ...).

        Args:
            centralized_critic: the value function takes all agents' observations at the same env
                step, the row's own agent first, then the others in game order, then a presence flag
                per other agent (MAPPO's centralized value; True, the default), or only the policy's
                own observation (RLlib's PPO; False). The actor always sees its own observation only.
            store_envs_in_checkpoints: include the sampling state in checkpoints, so that a restored
                run continues bit for bit: each env runner's (training and evaluation) sub-envs
                mid-episode, its episodes in progress and its process's random generators
                (:class:`DAMAPPOEnvRunner`), and the learner process's random generators (minibatch
                shuffling; with one learner process, ``num_learners`` 0 or 1: with several, their
                shuffling starts anew). Off by default: a restored run then starts new episodes.
                ``get_state(not_components=[COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS,
                COMPONENT_LEARNER_RNG])`` leaves them out of one checkpoint.
        """
        super().training(**kwargs)
        if centralized_critic is not NotProvided:
            self.centralized_critic = centralized_critic
        if store_envs_in_checkpoints is not NotProvided:
            self.store_envs_in_checkpoints = store_envs_in_checkpoints
        return self

    # -- the game: agents and their policies ----------------------------------------------------
    def centralized_policies(self) -> list:
        """The policies whose value function is centralized (after per-policy overrides)."""
        return [pid for pid in self.policies if bool(self.get_config_for_module(pid).centralized_critic)]

    @override(PPOConfig)
    def validate(self) -> None:
        super().validate()
        errors = []
        if not self.enable_rl_module_and_learner or not self.enable_env_runner_and_connector_v2:
            errors.append("DAMA-PPO runs on the new API stack only")
        overrides = self.algorithm_config_overrides_per_module or {}
        if self.policies and overrides:
            unknown = sorted(map(str, set(overrides) - set(self.policies)))
            if unknown:
                errors.append(
                    f"algorithm_config_overrides_per_module names unknown policies {unknown}; "
                    f"policies: {sorted(map(str, self.policies))}"
                )
        switches = {None: self.centralized_critic}
        for pid, values in overrides.items():
            if CENTRALIZED_CRITIC in dict(values):
                switches[pid] = dict(values)[CENTRALIZED_CRITIC]
        for pid, value in switches.items():
            if not _is_bool(value):
                where = "" if pid is None else f"policy {pid!r}: "
                errors.append(f"{where}centralized_critic must be True or False, got {value!r}")
        if not _is_bool(self.store_envs_in_checkpoints):
            errors.append(f"store_envs_in_checkpoints must be True or False, got {self.store_envs_in_checkpoints!r}")
        if errors:
            raise ValueError("DAMAPPOConfig: " + "; ".join(errors))
        if self.env_runner_cls is None and self.is_multi_agent and not self.output:  # RLlib's choice otherwise
            self.env_runner_cls = DAMAPPOEnvRunner
        if self.store_envs_in_checkpoints and not (
            isinstance(self.env_runner_cls, type) and issubclass(self.env_runner_cls, DAMAPPOEnvRunner)
        ):
            raise ValueError(
                "DAMAPPOConfig: store_envs_in_checkpoints needs DAMAPPOEnvRunner (the default of "
                f"multi-agent configs), but env_runner_cls is {self.env_runner_cls!r}"
            )
        if not self.is_multi_agent:
            if self.centralized_critic:
                raise ValueError(
                    "DAMAPPOConfig: a centralized critic needs a multi-agent config (config.multi_agent("
                    "policies=..., policy_mapping_fn=...)); for single-agent PPO set "
                    "training(centralized_critic=False)"
                )
            return
        central = self.centralized_policies()
        if not central:
            return
        mc = self.model_config
        if mc.get("vf_share_layers"):
            errors.append(
                "a centralized critic cannot share the actor's encoder: vf_share_layers must be False "
                "(the actor reads its own observation, the value function the joint one)"
            )
        if mc.get("use_lstm") or mc.get("use_attention"):
            errors.append("a centralized critic supports feed-forward models only: use_lstm must be False")
        for pid in central:
            c = self.get_config_for_module(pid)
            if not c.use_critic:
                errors.append(f"policy {pid!r}: a centralized critic needs use_critic=True (it is the value function)")
        if not self.add_default_connectors_to_learner_pipeline:
            errors.append(
                "a centralized critic needs RLlib's default learner connector pieces "
                "(add_default_connectors_to_learner_pipeline=True): the joint input goes in after "
                "AddObservationsFromEpisodesToBatch"
            )
        if errors:
            raise ValueError("DAMAPPOConfig: " + "; ".join(errors))
        if self.env is not None and self.policies:
            self.game_agents()  # checks policy_mapping_fn against the policies

    # -- RLlib hooks ----------------------------------------------------------------------------
    @override(PPOConfig)
    def get_default_rl_module_spec(self) -> RLModuleSpec:
        return RLModuleSpec(module_class=DAMAPPOTorchRLModule)

    @override(PPOConfig)
    def get_default_learner_class(self):
        return DAMAPPOTorchLearner

    @override(AlgorithmConfig)
    def get_multi_rl_module_spec(self, **kwargs):
        """RLlib's, and on the learner (not ``inference_only``) each centralized policy's module gets
        ``centralized_critic``, the joint input's width and its layout (every agent with its policy
        and observation width, from the connector-transformed, i.e. delay-augmented, spaces)."""
        spec = super().get_multi_rl_module_spec(**kwargs)
        specs = spec.rl_module_specs
        if kwargs.get("inference_only") or not self.is_multi_agent:
            return spec
        central = [pid for pid in specs if bool(self.get_config_for_module(pid).centralized_critic)]
        if not central or any(s.observation_space is None for s in specs.values()):
            return spec
        layout = []
        for aid, pid in self.game_agents():
            if pid not in specs:
                raise ValueError(f"DAMA-PPO: agent {aid!r} maps to policy {pid!r}, which has no RLModule")
            space = specs[pid].observation_space
            if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
                raise ValueError(
                    f"DAMA-PPO: a centralized critic concatenates flat observations, but agent {aid!r} "
                    f"(policy {pid!r}) has observation space {space!r}; with_delays flattens Dict, "
                    "Tuple and Discrete observations, or set centralized_critic=False"
                )
            layout.append([aid, pid, int(space.shape[0])])
        width = joint_obs_dim([w for _, _, w in layout])
        for pid in central:
            s = specs[pid]
            if not (isinstance(s.module_class, type) and issubclass(s.module_class, DAMAPPOTorchRLModule)):
                raise ValueError(
                    f"DAMA-PPO: policy {pid!r} has a centralized critic, which needs DAMAPPOTorchRLModule "
                    f"(or a subclass), but its RLModule is {s.module_class!r}; set centralized_critic=False "
                    "for it or derive your module from DAMAPPOTorchRLModule"
                )
            s.model_config = dict(
                _as_dict(s.model_config),
                **{CENTRALIZED_CRITIC: True, JOINT_OBS_DIM: width, JOINT_OBS_LAYOUT: layout},
            )
        return spec


class DAMAPPO(PPO):
    """DAMA-PPO: RLlib's PPO training step; the centralized value input comes from the learner's
    connector pipeline (:class:`~rllib_damarl.algorithms.dama_ppo.torch.DAMAPPOTorchLearner`).
    With ``store_envs_in_checkpoints`` its state adds the sampling state (see ``training()``)."""

    @classmethod
    @override(PPO)
    def get_default_config(cls) -> DAMAPPOConfig:
        return DAMAPPOConfig()

    @override(PPO)
    def get_state(self, components=None, *, not_components=None, **kwargs):
        state = super().get_state(components, not_components=not_components, **kwargs)

        def wanted(key: str) -> bool:
            return self._check_component(key, components, not_components)

        if self.config.store_envs_in_checkpoints:
            state.update(env_state.sampling_states(self, wanted))
            if wanted(COMPONENT_LEARNER_RNG):
                if self.config.num_learners <= 1:
                    result = next(iter(self.learner_group.foreach_learner(_rng_state)))
                    if not result.ok:
                        raise result.get()
                    state[COMPONENT_LEARNER_RNG] = result.get()
                elif log_once("dama_ppo_learner_rng"):
                    logger.warning(
                        f"DAMA-PPO with num_learners={self.config.num_learners}: the learners' random "
                        "generators are not saved, so a restored run shuffles its minibatches anew"
                    )
        return state

    @override(PPO)
    def set_state(self, state) -> None:
        super().set_state(state)
        env_state.set_sampling_states(self, state, "DAMA-PPO")
        # After the env runners': a local env runner shares the local learner's process.
        if COMPONENT_LEARNER_RNG in state and self.config.num_learners <= 1:
            self.learner_group.foreach_learner(_set_rng_state, state=state[COMPONENT_LEARNER_RNG])


def _rng_state(learner) -> dict:
    return env_state.process_rng_state()


def _set_rng_state(learner, state: dict) -> None:
    env_state.set_process_rng_state(state)
