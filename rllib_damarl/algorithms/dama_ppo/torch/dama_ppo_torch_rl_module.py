"""The DAMA-PPO RLModule: RLlib's default PPO torch module, with a centralized value function.

With ``model_config["centralized_critic"]`` False (or absent) it *is* RLlib's
``DefaultPPOTorchRLModule``: every method runs the parent's code, so the weights, their
initialization and the losses are RLlib PPO's (tested bit for bit).

With it True (set by :class:`~rllib_damarl.algorithms.dama_ppo.DAMAPPOConfig` on the learner's
modules of centralized policies):

* the actor is the parent's: its encoder (``encoder.actor_encoder``) and ``pi`` head read only
  ``batch["obs"]``, the policy's own (delay-augmented) observation x_i;
* the value function is ``vf(joint_critic_encoder(batch["joint_obs"]))``: an encoder of the same
  kind and size as RLlib's critic encoder (``fcnet_hiddens``, ``fcnet_activation``), built over the
  joint input (``model_config["joint_obs_dim"]`` wide; see ``joint_observations.py``), and a value
  head as RLlib's on top. The parent's own-observation critic encoder is not built.

``compute_values`` (used by RLlib's GAE connector and by the PPO loss) ignores the ``embeddings``
argument then, as those are the actor-side embeddings of the own observation. Env runners build
the module with ``inference_only=True`` and without the centralized settings: the actor only, as
for RLlib's PPO; the joint encoder is a non-inference attribute, never synced to them.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from ray.rllib.algorithms.ppo.ppo_catalog import PPOCatalog
from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
from ray.rllib.core.columns import Columns
from ray.rllib.core.models.base import ACTOR, ENCODER_OUT
from ray.rllib.core.rl_module.apis.value_function_api import ValueFunctionAPI
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.utils.annotations import override

from rllib_damarl.algorithms.dama_ppo.joint_observations import JOINT_OBS

CENTRALIZED_CRITIC = "centralized_critic"  # model_config key: the value function takes JOINT_OBS
JOINT_OBS_DIM = "joint_obs_dim"  # model_config key: its width
JOINT_OBS_LAYOUT = "joint_obs_layout"  # model_config key: [[agent, policy, obs width], ...] in game order
JOINT_CRITIC_ENCODER = "joint_critic_encoder"  # the attribute of the joint value encoder


class DAMAPPOTorchRLModule(DefaultPPOTorchRLModule):
    """See the module docstring."""

    @property
    def centralized(self) -> bool:
        return bool((self.model_config or {}).get(CENTRALIZED_CRITIC, False))

    @override(DefaultPPOTorchRLModule)
    def setup(self):
        if not self.centralized:
            super().setup()
            return
        mc = self.model_config
        if mc.get("vf_share_layers"):
            raise ValueError(
                "DAMA-PPO: a centralized critic cannot share the actor's encoder (vf_share_layers=True): "
                "the actor reads its own observation, the value function the joint one"
            )
        if mc.get("use_lstm") or mc.get("use_attention"):
            raise ValueError("DAMA-PPO: a centralized critic supports feed-forward models only (use_lstm=False)")
        if not isinstance(mc.get(JOINT_OBS_DIM), int) or mc[JOINT_OBS_DIM] <= 0:
            raise ValueError(
                f"DAMA-PPO: model_config[{JOINT_OBS_DIM!r}] must be the joint input's width, got "
                f"{mc.get(JOINT_OBS_DIM)!r} (DAMAPPOConfig.get_multi_rl_module_spec sets it)"
            )
        # RLlib's modules first, in RLlib's order, so that the actor starts from the weights RLlib's PPO
        # (and the independent variant) draws for the same seed; then the own-observation critic encoder
        # goes (the encoder runs the actor only, as on env runners) and the joint one comes in.
        super().setup()
        self.encoder.critic_encoder = None
        self.encoder.config.inference_only = True
        if self.inference_only:
            return
        joint_space = gym.spaces.Box(-np.inf, np.inf, (mc[JOINT_OBS_DIM],), np.float32)
        joint_catalog = PPOCatalog(joint_space, self.action_space, mc)
        encoder_config = joint_catalog.actor_critic_encoder_config.base_encoder_config
        # Drawn from a stream of their own, so the modules built after this one draw what they would
        # have drawn in RLlib's PPO too.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(torch.randint(0, 2**31 - 1, ())))
            setattr(self, JOINT_CRITIC_ENCODER, encoder_config.build(framework=self.framework))
            self.vf = joint_catalog.build_vf_head(framework=self.framework)  # over the joint encoder's output

    @override(DefaultPPOTorchRLModule)
    def get_non_inference_attributes(self) -> list[str]:
        return super().get_non_inference_attributes() + ([JOINT_CRITIC_ENCODER] if self.centralized else [])

    @override(RLModule)
    def _forward_train(self, batch: dict[str, Any], **kwargs) -> dict[str, Any]:
        if not self.centralized:
            return super()._forward_train(batch, **kwargs)
        encoder_outs = self.encoder(batch)  # the actor encoder: batch["obs"] only
        return {Columns.ACTION_DIST_INPUTS: self.pi(encoder_outs[ENCODER_OUT][ACTOR])}

    @override(ValueFunctionAPI)
    def compute_values(self, batch: dict[str, Any], embeddings: Any | None = None):
        if not self.centralized:
            return super().compute_values(batch, embeddings=embeddings)
        if JOINT_OBS not in batch:
            raise KeyError(
                f"DAMA-PPO: a centralized value function needs the batch column {JOINT_OBS!r}, which "
                "DAMA-PPO's learner connector (JointObservations) adds"
            )
        joint_encoder = getattr(self, JOINT_CRITIC_ENCODER)
        embeddings = joint_encoder({Columns.OBS: batch[JOINT_OBS]})[ENCODER_OUT]
        return self.vf(embeddings).squeeze(-1)
