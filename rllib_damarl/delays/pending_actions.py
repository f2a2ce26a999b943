"""The delay-aware observation: an env-to-module connector that appends each delay-aware agent's
pending actions to its observation (the paper's Definition 5: ``x_i = (o_i, pending actions of i)``).

The pending actions are the agent's last ``ceil(k_i) + d_i`` chosen actions, oldest first, exactly
as the delayed world holds and executes them: :class:`~rllib_damarl.DelayedMultiAgentEnv`
publishes them in ``infos[agent]["pending_actions"]`` at every reset and step, and this connector
reads them from the episode's latest infos. Reading the world's own queue (rather than rebuilding it
from the episode's action history) makes the augmented observation right by construction: at episode
start (initial actions), across episode-chunk boundaries (no lookback horizon needed), during
random-action warm-up (whose actions bypass the module-to-env pipeline) and whatever units the
RLModule emits (the queue holds the actions in the env's units, after unsquashing and clipping).

With ``observe_delay`` the observation also carries, after the pending actions, the delay each of
them was sent with (``infos[agent]["pending_delays"]``, divided by the agent's maximum delay, so
in [0, 1]; 0 for the initial actions of the episode start). For a delay that varies this is what
the pending actions alone do not say: which of them have reached the actuator. Per-episode random
delays: the episode's delay, so the state is Markov again. Per-step random delays: with each
action's delay and its age (its slot) the agent knows which one executes at every coming step (the
most recently chosen among those with delay <= age), so it is Markov too, given the delays of the
actions still to be chosen are drawn independently. The delays are the world's: a real system learns
an action's delay from a timestamped acknowledgement, so treat it as information the agent may not
have before the action arrives.

Discrete actions are one-hot encoded, MultiDiscrete as concatenated one-hots, Box actions flattened.
A non-Box observation (Discrete, Dict, Tuple, ...) is flattened first, as RLlib's
FlattenObservations does, for every agent (delay-aware or not), so the modules see Box observations.
The augmented observation is written back into the episode, so OBS and NEXT_OBS in any replay buffer
are the augmented ones, and the observation spaces the RLModules see are updated.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.utils.annotations import override
from typing_extensions import Unpack

from rllib_damarl.delays.config import (
    AgentID,
    DelayConfig,
    DelayKeywords,
    DelaySpec,
    PolicyID,
    resolve_spec,
)
from rllib_damarl.delays.keys import AGENT, PENDING_ACTIONS, PENDING_DELAYS
from rllib_damarl.delays.spaces import action_encoder
from rllib_damarl.delays.world import find_delayed_env


def flat_observation_space(obs_space: gym.Space, aid: AgentID) -> gym.spaces.Box:
    """The Box an observation of ``obs_space`` is flattened into (as gymnasium's ``flatten_space``
    and RLlib's FlattenObservations do it: Discrete one-hot, Dict and Tuple concatenated in the
    space's order); a Box is kept as is (flattened).

    Raises:
        ValueError: for spaces without a fixed-size flat form (Graph, Sequence, Text, ...).
    """
    if isinstance(obs_space, gym.spaces.Box):
        return obs_space
    try:
        flat = gym.spaces.flatten_space(obs_space)
    except NotImplementedError:
        flat = None
    if not isinstance(flat, gym.spaces.Box) or not flat.shape:
        raise ValueError(
            f"agent {aid!r}: its observation space {obs_space!r} has no fixed-size flat form, so "
            "neither pending actions nor a DAMA-DDPG actor can take it; give the env a Box, "
            "Discrete, MultiDiscrete, MultiBinary, Dict or Tuple observation space"
        )
    return flat


class Augmentation:
    """How one agent's observation is augmented: ``length`` pending actions (and with a
    ``delay_scale``, their delays divided by it) after the flattened observation (a non-Box
    observation is flattened: see :func:`flat_observation_space`; ``length`` 0 only flattens)."""

    __slots__ = ("length", "obs_space", "flatten", "obs_dim", "width", "write", "space", "initial", "delay_scale")

    def __init__(
        self,
        obs_space: gym.Space,
        act_space: gym.Space,
        length: int,
        initial: Any,
        aid: AgentID,
        delay_scale: float | None = None,
    ):
        flat = flat_observation_space(obs_space, aid)
        self.obs_space, self.flatten = obs_space, flat is not obs_space
        obs_space = flat
        self.length = length
        self.obs_dim = int(np.prod(obs_space.shape))
        self.width, low, high, self.write = action_encoder(act_space)
        self.initial = initial
        self.delay_scale = delay_scale  # None: the delays are not observed
        n_delays = 0 if delay_scale is None else length
        self.space = gym.spaces.Box(
            low=np.concatenate(
                [obs_space.low.reshape(-1).astype(np.float32), np.tile(low, length), np.zeros(n_delays, np.float32)]
            ),
            high=np.concatenate(
                [obs_space.high.reshape(-1).astype(np.float32), np.tile(high, length), np.ones(n_delays, np.float32)]
            ),
            dtype=np.float32,
        )

    def augment(self, obs: Any, pending: tuple, delays: tuple | None = None) -> np.ndarray:
        out = np.empty(self.space.shape, np.float32)
        out[: self.obs_dim] = (gym.spaces.flatten(self.obs_space, obs) if self.flatten else np.asarray(obs)).reshape(-1)
        for j, a in enumerate(pending):
            lo = self.obs_dim + j * self.width
            self.write(a, out[lo : lo + self.width])
        if self.delay_scale is not None:
            out[self.obs_dim + self.length * self.width :] = np.asarray(delays, np.float32) / self.delay_scale
        return out


def augmentation_for(
    obs_space: gym.Space,
    act_space: gym.Space,
    length: int,
    initial: Any,
    aid: AgentID,
    delay_scale: float | None = None,
) -> Augmentation | None:
    """The :class:`Augmentation` of an agent with ``length`` pending actions, or None where there is
    nothing to do (no pending actions and a Box observation: the observation passes as it is)."""
    if length == 0 and isinstance(obs_space, gym.spaces.Box):
        return None
    return Augmentation(obs_space, act_space, length, initial, aid, delay_scale)


class PendingActions(ConnectorV2):
    """Appends each delay-aware agent's pending actions (oldest first) to its observation.

    Takes the same delay keywords as :class:`~rllib_damarl.DelayedMultiAgentEnv` (so one delay
    configuration drives both), plus ``aware``: a bool, or a mapping from policy (or agent) ids to
    bools; delay-unaware agents keep their raw observation; and ``observe_delay`` (the same form,
    for delay-aware agents): the delays of the pending actions too (see the module docstring). Or ``spec``: the
    delays already
    resolved (a :class:`~rllib_damarl.delays.config.DelaySpec`, as :meth:`for_env` takes it from the
    delayed env; the keywords are then not read). Use it as::

        config.env_runners(env_to_module_connector=lambda env, spaces, device: PendingActions(action_delay=2))

    or let :func:`~rllib_damarl.with_delays` wire it together with the delayed env. The connector
    checks that the world's queue has the length its delays imply, and at episode start that it
    holds the configured initial actions: a world and an agent that disagree fail loudly.
    """

    def __init__(
        self,
        input_observation_space: gym.Space | None = None,
        input_action_space: gym.Space | None = None,
        *,
        aware: bool | Mapping[Any, bool] = True,
        observe_delay: bool | Mapping[Any, bool] = False,
        policy_of: Mapping[AgentID, PolicyID] | None = None,
        spec: DelaySpec | None = None,
        **delays: Unpack[DelayKeywords],
    ):
        # Attributes first: the base class recomputes the output spaces as soon as it has input spaces.
        self.spec = spec
        self.delay_config = DelayConfig.from_dict(delays)
        self.aware = aware
        self.observe_delay = observe_delay
        self.policy_of = dict(policy_of) if policy_of else None
        self._augmentations: dict[AgentID, Augmentation] = {}
        super().__init__(input_observation_space, input_action_space)

    @classmethod
    def for_env(cls, env: Any) -> PendingActions:
        """A connector configured from the delays and delay awareness recorded in the
        :class:`DelayedMultiAgentEnv` inside ``env`` (an env runner's vector env, or the delayed env)."""
        return cls(spec=find_delayed_env(env).delay_spec)

    @property
    def augmented_agents(self) -> dict[AgentID, int]:
        """Agent id -> number of pending actions appended to its observation."""
        return {aid: aug.length for aid, aug in self._augmentations.items() if aug.length}

    def augment(self, agent_id: AgentID, obs: Any, pending: tuple, delays: tuple | None = None) -> np.ndarray:
        """``obs`` with ``pending`` (oldest first) appended, and with ``observe_delay`` their
        ``delays``, as this connector writes it."""
        return self._augmentations[agent_id].augment(obs, pending, delays)

    @override(ConnectorV2)
    def recompute_output_observation_space(self, input_observation_space, input_action_space):
        if not isinstance(input_action_space, gym.spaces.Dict):  # a single-agent env runner: the one agent
            return self.recompute_output_observation_space(
                gym.spaces.Dict({AGENT: input_observation_space}), gym.spaces.Dict({AGENT: input_action_space})
            )[AGENT]
        agents = list(input_action_space.spaces)
        act_spaces = dict(input_action_space.spaces)
        spec = self.spec or resolve_spec(
            self.delay_config.resolve(agents, act_spaces, self.policy_of),
            self.aware,
            self.observe_delay,
            agents,
            self.policy_of,
        )
        delays = spec.delays
        self._augmentations = {}
        out = {}
        for aid, obs_space in input_observation_space.spaces.items():
            aug = augmentation_for(
                obs_space,
                act_spaces[aid],
                spec.augmented_length(aid),
                delays[aid].initial_action,
                aid,
                spec.delay_scale(aid),
            )
            if aug is None:
                out[aid] = obs_space
                continue
            self._augmentations[aid] = aug
            out[aid] = aug.space
        return gym.spaces.Dict(out)

    def augment_from_info(self, agent_id: AgentID, obs: Any, info: Mapping, at_reset: bool) -> np.ndarray:
        """``obs`` with the pending actions the world published in ``info`` appended (raw ``obs``
        for an agent that is not augmented), after checking that the world's queue agrees with
        this connector's delays (its length, and at reset its initial actions). Both sampling
        paths call this: the episode-based one through ``__call__``, DAMA-DDPG's
        :class:`~rllib_damarl.algorithms.dama_ddpg.JointEnvRunner` directly.

        Raises:
            ValueError: if ``info`` has no pending actions (the env is not a DelayedMultiAgentEnv)
                or the world's queue disagrees with the connector's delays.
        """
        aug = self._augmentations.get(agent_id)
        if aug is None:
            return obs
        if aug.length == 0:  # a delay-unaware (or undelayed) agent's non-Box observation: flattened only
            return aug.augment(obs, ())
        pending = info.get(PENDING_ACTIONS)
        if pending is None:
            raise ValueError(
                f"agent {agent_id!r}: no infos['{PENDING_ACTIONS}'] in the episode; PendingActions "
                "reads the queue of a DelayedMultiAgentEnv, so wrap the env in one (with_delays does both)"
            )
        if len(pending) != aug.length:
            raise ValueError(
                f"agent {agent_id!r}: the env holds {len(pending)} pending actions but PendingActions "
                f"expects {aug.length}; the env's delays and the connector's delays disagree"
            )
        if at_reset and any(not np.array_equal(a, aug.initial) for a in pending):
            raise ValueError(
                f"agent {agent_id!r}: the env's initial actions {list(pending)} differ from the "
                f"connector's initial action {aug.initial!r}"
            )
        delays = None
        if aug.delay_scale is not None:
            delays = info.get(PENDING_DELAYS)
            if delays is None or len(delays) != aug.length:
                raise ValueError(
                    f"agent {agent_id!r}: observe_delay needs infos['{PENDING_DELAYS}'] with "
                    f"{aug.length} delays from the DelayedMultiAgentEnv, got {delays!r}"
                )
        return aug.augment(obs, pending, delays)

    def __call__(self, *, rl_module, batch, episodes, explore=None, shared_data=None, **kwargs):
        for sa in self.single_agent_episode_iterator(episodes, agents_that_stepped_only=True):
            aid = AGENT if sa.agent_id is None else sa.agent_id  # None: a single-agent episode
            aug = self._augmentations.get(aid)
            if aug is None:
                continue
            obs = sa.get_observations(-1)
            if np.shape(obs) == aug.space.shape:  # already augmented (final obs of a done episode)
                continue
            sa.set_observations(at_indices=-1, new_data=self.augment_from_info(aid, obs, sa.get_infos(-1), sa.t == 0))
            sa.observation_space = aug.space
        return batch
