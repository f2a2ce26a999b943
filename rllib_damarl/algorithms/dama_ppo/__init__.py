"""DAMA-PPO: config, algorithm, env runner, the joint value input's learner connector piece, torch learner and
RLModule, and the four variants as switches."""

from rllib_damarl.algorithms.dama_ppo.dama_ppo import COMPONENT_LEARNER_RNG, DAMAPPO, DAMAPPOConfig
from rllib_damarl.algorithms.dama_ppo.env_runner import DAMAPPOEnvRunner
from rllib_damarl.algorithms.dama_ppo.joint_observations import (
    JOINT_OBS,
    EnvStepTable,
    JointObservations,
    joint_obs_dim,
)
from rllib_damarl.algorithms.dama_ppo.torch import DAMAPPOTorchLearner, DAMAPPOTorchRLModule
from rllib_damarl.algorithms.dama_ppo.variants import VARIANTS, variant_name
from rllib_damarl.integration.env_state import COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS

__all__ = [
    "COMPONENT_ENV_RUNNER_ENVS",
    "COMPONENT_EVAL_ENV_RUNNER_ENVS",
    "COMPONENT_LEARNER_RNG",
    "DAMAPPO",
    "DAMAPPOConfig",
    "DAMAPPOEnvRunner",
    "DAMAPPOTorchLearner",
    "DAMAPPOTorchRLModule",
    "EnvStepTable",
    "JOINT_OBS",
    "JointObservations",
    "VARIANTS",
    "joint_obs_dim",
    "variant_name",
]
