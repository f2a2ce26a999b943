"""The DAMA-DDPG RLModule: a deterministic actor mu(x) on the policy's own (augmented) observation,
and, on the learner only, a critic Q(critic input) plus target copies of both.

Actions. Box: ``low + (tanh(pre) + 1) / 2 * (high - low)``, i.e. always inside the bounds, in env
units; exploration adds Gaussian noise of std ``scale(t) * (high - low) / 2`` and clips to the
bounds (``scale`` anneals linearly from ``exploration_initial_scale`` to
``exploration_final_scale`` over ``exploration_anneal_timesteps`` env steps). Discrete: the actor
emits logits; env runners explore with a hard Gumbel-softmax sample, act greedily with argmax; the
learner uses the straight-through Gumbel-softmax in the actor loss and one-hot actions in the
critic.

The critic's input size comes from ``model_config["critic_input_dim"]`` (the config computes it
from the game's agents: all agents' observations and actions for a centralized critic, the
policy's own for a decentralized one). With ``twin_q`` the learner holds a second critic
``critic_2`` (clipped double-Q, TD3 / MATD3), and ``target_action_noise`` > 0 smooths the target
policy: ``mu'(x') + clip(N(0, sigma^2), -c, c)``, clipped to the bounds, with ``sigma`` and ``c``
(``target_action_noise_clip``) as fractions of half the action range (Box actions only).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.utils import make_target_network
from ray.rllib.core.rl_module.apis import InferenceOnlyAPI, TargetNetworkAPI
from ray.rllib.core.rl_module.torch.torch_rl_module import TorchRLModule
from ray.rllib.utils.annotations import override

ACTOR_PRE = "actor_pre"  # actor pre-activations (logits for Discrete), for the regularizer
PI_ACTION = "pi_action"  # mu(x) as the critic sees it (differentiable; straight-through one-hot)
TARGET_NEXT_ACTION = "target_next_action"  # mu'(x') as the critic sees it
LEARNER_NOISE_RNG_STATE = "learner_noise_rng_state"  # in get_state(): the learner's noise stream


def action_width(space: gym.Space) -> int:
    """How many critic inputs one action takes: n for Discrete (one-hot), the flat size for Box."""
    if isinstance(space, gym.spaces.Discrete):
        return int(space.n)
    if isinstance(space, gym.spaces.Box):
        return int(np.prod(space.shape))
    raise ValueError(f"DAMA-DDPG supports Box and Discrete actions, got {space!r}")


# Noise streams are CPU generators, whatever the module's device: a stream draws the same numbers on
# every device, and its state checkpoints anywhere. The draws then move to the tensor's device.
def _gaussian(like: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Standard normal noise shaped like ``like``, from ``generator``, on ``like``'s device."""
    return torch.randn(like.shape, generator=generator, dtype=like.dtype).to(like.device)


def _exponential(like: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Exponential(1) noise shaped like ``like``, from ``generator``, on ``like``'s device."""
    return torch.empty(like.shape, dtype=like.dtype).exponential_(generator=generator).to(like.device)


def mlp(inputs: int, hiddens: list[int], outputs: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hiddens:
        layers += [nn.Linear(inputs, h), nn.ReLU()]
        inputs = h
    layers.append(nn.Linear(inputs, outputs))
    return nn.Sequential(*layers)


def exploration_scale(t: int | None, initial: float, final: float, anneal_timesteps: int) -> float:
    """Linear schedule from ``initial`` (t=0) to ``final`` (t >= anneal_timesteps)."""
    if not t or anneal_timesteps <= 0:
        return initial if not t else final
    frac = min(1.0, t / anneal_timesteps)
    return initial + frac * (final - initial)


class DAMADDPGTorchRLModule(TorchRLModule, TargetNetworkAPI, InferenceOnlyAPI):
    """See the module docstring. ``model_config`` keys: actor_hiddens, critic_hiddens,
    critic_input_dim (learner only), gumbel_tau, exploration_initial_scale,
    exploration_final_scale, exploration_anneal_timesteps, noise_stream (the policy's index)."""

    @override(TorchRLModule)
    def setup(self):
        mc = self.model_config
        # Small MLPs: one intra-op thread per process (more threads on few cores is erratic and slow,
        # and env runners and learners share the cores). Set in every process that builds the module.
        torch.set_num_threads(int(mc.get("torch_num_threads", 1)))
        if not isinstance(self.observation_space, gym.spaces.Box):
            raise ValueError(f"DAMA-DDPG needs Box observations, got {self.observation_space!r}")
        self.discrete = isinstance(self.action_space, gym.spaces.Discrete)
        self.obs_dim = int(np.prod(self.observation_space.shape))
        self.act_width = action_width(self.action_space)
        self.actor = mlp(self.obs_dim, list(mc["actor_hiddens"]), self.act_width)
        if not self.discrete:
            low = torch.as_tensor(self.action_space.low.reshape(-1), dtype=torch.float32)
            high = torch.as_tensor(self.action_space.high.reshape(-1), dtype=torch.float32)
            if not (torch.isfinite(low).all() and torch.isfinite(high).all()):
                raise ValueError(f"DAMA-DDPG needs bounded Box actions, got {self.action_space!r}")
            self.register_buffer("action_low", low)
            self.register_buffer("action_high", high)
        self.twin_q = bool(mc.get("twin_q", False))
        self.target_action_noise = float(mc.get("target_action_noise", 0.0))
        if self.target_action_noise > 0 and self.discrete:
            raise ValueError(
                "target_action_noise (target policy smoothing) needs Box actions; "
                f"this policy's action space is {self.action_space!r}"
            )
        if not self.inference_only:
            self.critic = mlp(int(mc["critic_input_dim"]), list(mc["critic_hiddens"]), 1)
            if self.twin_q:
                self.critic_2 = mlp(int(mc["critic_input_dim"]), list(mc["critic_hiddens"]), 1)
        # This policy's own exploration noise stream, seeded from the process's torch seed (RLlib
        # seeds it with config.seed + the env runner's index) and the policy's index: exploration
        # does not depend on what else draws from torch's global RNG, nor on the order policies act.
        self.noise_rng = torch.Generator().manual_seed(
            (torch.initial_seed() + 1_000_003 * (1 + int(mc.get("noise_stream", 0)))) % 2**63
        )

    # -- TargetNetworkAPI ---------------------------------------------------------------------
    @override(TargetNetworkAPI)
    def make_target_networks(self) -> None:
        self.target_actor = make_target_network(self.actor)
        self.target_critic = make_target_network(self.critic)
        if self.twin_q:
            self.target_critic_2 = make_target_network(self.critic_2)
        # The learner's own stream for target policy smoothing and the actor loss's Gumbel-softmax
        # samples (seeded like the exploration noise).
        self.target_noise_rng = torch.Generator().manual_seed(
            (torch.initial_seed() + 7_000_003 * (1 + int(self.model_config.get("noise_stream", 0)))) % 2**63
        )

    def critics(self) -> list[nn.Module]:
        """The trained critics: ``[critic]``, or ``[critic, critic_2]`` with ``twin_q``."""
        return [self.critic, self.critic_2] if self.twin_q else [self.critic]

    def target_critics(self) -> list[nn.Module]:
        return [self.target_critic, self.target_critic_2] if self.twin_q else [self.target_critic]

    @override(TargetNetworkAPI)
    def get_target_network_pairs(self):
        return [(self.actor, self.target_actor)] + list(zip(self.critics(), self.target_critics()))

    @override(TargetNetworkAPI)
    def forward_target(self, batch: dict[str, Any]) -> dict[str, Any]:
        """mu'(x') as the critic sees it; with target policy smoothing, plus clipped Gaussian noise."""
        action = self._critic_action(self.target_actor(batch[Columns.NEXT_OBS]), target=True)
        if self.target_action_noise > 0:
            half_range = 0.5 * (self.action_high - self.action_low)
            clip = float(self.model_config.get("target_action_noise_clip", 0.5)) * half_range
            noise = self.target_action_noise * half_range * _gaussian(action, self.target_noise_rng)
            action = action + torch.max(torch.min(noise, clip), -clip)
            action = torch.max(torch.min(action, self.action_high), self.action_low)
        return {TARGET_NEXT_ACTION: action}

    # -- state: the learner's random stream travels with checkpoints, not with weight syncs ------
    @override(TorchRLModule)
    def get_state(self, components=None, *, not_components=None, inference_only: bool = False, **kwargs):
        """The weights; unless ``inference_only`` (a weight sync to env runners), also the state of
        the learner's noise stream (target smoothing, Gumbel samples), so that a restored run draws
        what the uninterrupted one would. (The env runners' exploration streams travel with the
        algorithm's state: RLlib leaves env-runner modules out of checkpoints.)"""
        state = super().get_state(components, not_components=not_components, inference_only=inference_only, **kwargs)
        if not inference_only and hasattr(self, "target_noise_rng"):
            state[LEARNER_NOISE_RNG_STATE] = self.target_noise_rng.get_state().numpy()
        return state

    @override(TorchRLModule)
    def set_state(self, state) -> None:
        state = dict(state)
        stream = state.pop(LEARNER_NOISE_RNG_STATE, None)
        super().set_state(state)
        if stream is not None and hasattr(self, "target_noise_rng"):
            self.target_noise_rng.set_state(torch.as_tensor(np.asarray(stream), dtype=torch.uint8))

    # -- InferenceOnlyAPI: what env runners do not get ------------------------------------------
    @override(InferenceOnlyAPI)
    def get_non_inference_attributes(self) -> list[str]:
        return ["critic", "critic_2", "target_critic", "target_critic_2", "target_actor"]

    # -- actions --------------------------------------------------------------------------------
    def squash(self, pre: torch.Tensor) -> torch.Tensor:
        """Actor pre-activations -> Box actions inside [low, high]."""
        return self.action_low + (torch.tanh(pre) + 1.0) * 0.5 * (self.action_high - self.action_low)

    def _critic_action(self, pre: torch.Tensor, target: bool = False) -> torch.Tensor:
        if not self.discrete:
            return self.squash(pre)
        if target:
            return F.one_hot(pre.argmax(-1), self.act_width).float()
        # Hard Gumbel-softmax (straight-through), as F.gumbel_softmax, with this module's stream:
        gumbel = -_exponential(pre, self.target_noise_rng).log()
        soft = F.softmax((pre + gumbel) / self.model_config["gumbel_tau"], dim=-1)
        hard = F.one_hot(soft.argmax(-1), self.act_width).to(soft.dtype)
        return hard - soft.detach() + soft

    def actions_to_critic_input(self, actions: torch.Tensor) -> torch.Tensor:
        """Replay-buffer actions -> critic inputs (one-hot for Discrete)."""
        if self.discrete:
            return F.one_hot(actions.long(), self.act_width).float()
        return actions.float()

    # -- forward passes -------------------------------------------------------------------------
    def _actor_no_grad(self, obs: torch.Tensor) -> torch.Tensor:
        """``self.actor(obs)`` (no gradient): the same ops, each layer's function called directly
        rather than through ``Module.__call__`` (a few microseconds a layer, on every env step)."""
        x = obs
        for layer in self.actor:
            x = F.linear(x, layer.weight, layer.bias) if isinstance(layer, nn.Linear) else torch.relu(x)
        return x

    @override(TorchRLModule)
    def _forward_inference(self, batch, **kwargs):
        with torch.no_grad():
            pre = self._actor_no_grad(batch[Columns.OBS].float())
            action = pre.argmax(-1) if self.discrete else self.squash(pre)
        return {Columns.ACTIONS: action}

    @override(TorchRLModule)
    def _forward_exploration(self, batch, t: int | None = None, **kwargs):
        mc = self.model_config
        with torch.no_grad():
            pre = self._actor_no_grad(batch[Columns.OBS].float())
            if self.discrete:  # a hard Gumbel-softmax sample: argmax(logits + Gumbel noise)
                gumbel = -_exponential(pre, self.noise_rng).log()
                return {Columns.ACTIONS: (pre + gumbel).argmax(-1)}
            action = self.squash(pre)
            scale = exploration_scale(
                t, mc["exploration_initial_scale"], mc["exploration_final_scale"], mc["exploration_anneal_timesteps"]
            )
            if scale > 0:
                half_range = 0.5 * (self.action_high - self.action_low)
                action = action + scale * half_range * _gaussian(action, self.noise_rng)
                action = torch.max(torch.min(action, self.action_high), self.action_low)
        return {Columns.ACTIONS: action}

    @override(TorchRLModule)
    def _forward_train(self, batch, **kwargs):
        pre = self.actor(batch[Columns.OBS].float())
        out = {ACTOR_PRE: pre, PI_ACTION: self._critic_action(pre)}
        with torch.no_grad():
            out.update(self.forward_target(batch))
        return out


def critic_view(pid: str, config) -> set | None:
    """The policies whose agents policy ``pid``'s centralized critic sees (always ``pid``'s own;
    None: every agent)."""
    return None if config.critic_policies is None else {*config.critic_policies, pid}
