"""Torch implementations of the DAMA-DDPG learner and RLModule."""
