"""rllib-damarl: delay-aware multi-agent reinforcement learning for Ray RLlib.

Public API:

* :class:`DAMADDPGConfig` / :class:`DAMADDPG` - the paper's algorithm (and its MA, DA, DDPG
  ablations as per-policy switches) on RLlib's new API stack.
* :class:`DelayedMultiAgentEnv` - the delayed world (per-agent action / observation delays).
* :class:`PendingActions` - the delay-aware observation (an env-to-module connector).
* :func:`with_delays` - both, from one delay configuration, on any ``AlgorithmConfig``.
* :class:`DelayConfig` / :class:`AgentDelay` - the delay configuration and its per-agent resolution.
* :class:`ConstantDelay` / :class:`RandomDelay` - delay models (per episode, per step, conservative),
  accepted wherever a delay is.
* :class:`EpisodeMetrics` - task metrics (e.g. predator-prey touches) in RLlib's results.
* :func:`trial_name` - Tune trial names after the user's env (not ``damarl/delayed``).

Importing the package runs :func:`register`: the Tune trainable ``"DAMADDPG"`` and the env names ``damarl/mpe_speaker_listener``,
``damarl/mpe_spread``, ``damarl/mpe_tag``, ``damarl/stop_on_target`` and ``damarl/delayed``.
"""

from rllib_damarl.algorithms.dama_ddpg import DAMADDPG, DAMADDPGConfig, JointReplayBuffer
from rllib_damarl.callbacks import EpisodeMetrics
from rllib_damarl.delay_models import ConstantDelay, DelayModel, RandomDelay
from rllib_damarl.delayed_env import DelayedMultiAgentEnv
from rllib_damarl.delayed_env_config import trial_name
from rllib_damarl.delays import AgentDelay, DelayConfig
from rllib_damarl.envs import MPEEnv
from rllib_damarl.pending_actions import PendingActions
from rllib_damarl.registration import register, register_envs
from rllib_damarl.with_delays import with_delays

__version__ = "0.1.0"

register()

__all__ = [
    "DAMADDPG",
    "DAMADDPGConfig",
    "JointReplayBuffer",
    "AgentDelay",
    "ConstantDelay",
    "DelayModel",
    "RandomDelay",
    "DelayConfig",
    "DelayedMultiAgentEnv",
    "EpisodeMetrics",
    "MPEEnv",
    "PendingActions",
    "register",
    "register_envs",
    "trial_name",
    "with_delays",
]
