"""DAMA-DDPG: config, algorithm, torch learner and RLModule, joint replay buffer."""

from rllib_damarl.algorithms.dama_ddpg.dama_ddpg import DAMADDPG, DAMADDPGConfig
from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointReplayBuffer

__all__ = ["DAMADDPG", "DAMADDPGConfig", "JointReplayBuffer"]
