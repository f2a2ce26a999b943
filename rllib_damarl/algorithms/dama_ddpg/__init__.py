"""DAMA-DDPG: config, algorithm, lean env runner, torch learner and RLModule, joint replay buffer, and the
paper's four variants as switches."""

from rllib_damarl.algorithms.dama_ddpg.dama_ddpg import (
    COMPONENT_ENV_STEPS_NOT_TRAINED,
    COMPONENT_EVAL_EXPLORATION_NOISE,
    COMPONENT_EXPLORATION_NOISE,
    COMPONENT_JOINT_REPLAY_BUFFER,
    DAMADDPG,
    DAMADDPGConfig,
)
from rllib_damarl.algorithms.dama_ddpg.joint_env_runner import EpisodeSummary, JointEnvRunner
from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointReplayBuffer, JointSamples
from rllib_damarl.algorithms.dama_ddpg.variants import VARIANTS, variant_name
from rllib_damarl.integration.env_state import COMPONENT_ENV_RUNNER_ENVS, COMPONENT_EVAL_ENV_RUNNER_ENVS

__all__ = [
    "COMPONENT_ENV_RUNNER_ENVS",
    "COMPONENT_ENV_STEPS_NOT_TRAINED",
    "COMPONENT_EVAL_ENV_RUNNER_ENVS",
    "COMPONENT_EVAL_EXPLORATION_NOISE",
    "COMPONENT_EXPLORATION_NOISE",
    "COMPONENT_JOINT_REPLAY_BUFFER",
    "DAMADDPG",
    "DAMADDPGConfig",
    "EpisodeSummary",
    "JointEnvRunner",
    "JointReplayBuffer",
    "JointSamples",
    "VARIANTS",
    "variant_name",
]
