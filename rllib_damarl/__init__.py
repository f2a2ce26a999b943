"""rllib-damarl: delay-aware multi-agent reinforcement learning for Ray RLlib.

Public API:

* :class:`DAMADDPGConfig` / :class:`DAMADDPG` - the paper's algorithm (and its MA, DA, DDPG
  ablations as per-policy switches) on RLlib's new API stack.
* :class:`DAMAPPOConfig` / :class:`DAMAPPO` - RLlib's PPO with a centralized value function
  (delay-aware MAPPO; its MA-PPO, DA-PPO, PPO ablations as per-policy switches).
* :class:`DelayedMultiAgentEnv` - the delayed world (per-agent action / observation delays).
* :class:`PendingActions` - the delay-aware observation (an env-to-module connector).
* :func:`with_delays` - both, from one delay configuration, on any ``AlgorithmConfig``.
* :class:`DelayConfig` / :class:`AgentDelay` - the delay configuration and its per-agent resolution.
* :class:`ConstantDelay` / :class:`RandomDelay` - delay models (per episode, per step, conservative),
  accepted wherever a delay is.
* :class:`EpisodeMetrics` - task metrics (e.g. predator-prey touches) in RLlib's results.
* :func:`trial_name` - Tune trial names after the user's env (not ``damarl/delayed``).

Importing the package runs :func:`register`: the Tune trainables ``"DAMADDPG"`` and ``"DAMAPPO"``
and the env names
``damarl/mpe_speaker_listener``,
``damarl/mpe_spread``, ``damarl/mpe_tag``, ``damarl/intersection``, ``damarl/stop_on_target``,
``damarl/delayed`` and ``damarl/delayed_single``.
"""

from rllib_damarl import _moved
from rllib_damarl._version import __version__ as __version__
from rllib_damarl.algorithms.dama_ddpg import DAMADDPG, DAMADDPGConfig, JointReplayBuffer
from rllib_damarl.algorithms.dama_ppo import DAMAPPO, DAMAPPOConfig
from rllib_damarl.delays.config import AgentDelay, DelayConfig
from rllib_damarl.delays.models import ConstantDelay, DelayModel, RandomDelay
from rllib_damarl.delays.pending_actions import PendingActions
from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.envs import MPEEnv
from rllib_damarl.integration.callbacks import EpisodeMetrics
from rllib_damarl.integration.env_config import trial_name
from rllib_damarl.integration.env_factory import register_envs
from rllib_damarl.integration.with_delays import with_delays
from rllib_damarl.tune.registration import register

_moved.install()  # the old flat module paths, for one release
register()

__all__ = [
    "DAMADDPG",
    "DAMADDPGConfig",
    "DAMAPPO",
    "DAMAPPOConfig",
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
