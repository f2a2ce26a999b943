"""DAMA-PPO's torch learner and RLModule."""

from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_learner import DAMAPPOTorchLearner
from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_rl_module import DAMAPPOTorchRLModule

__all__ = ["DAMAPPOTorchLearner", "DAMAPPOTorchRLModule"]
