"""The paper's MPE tasks (mpe2) as RLlib MultiAgentEnvs.

Registered names (see :func:`rllib_damarl.integration.env_factory.register_envs`):

* ``damarl/mpe_speaker_listener`` - cooperative communication (speaker_0, listener_0)
* ``damarl/mpe_spread`` - cooperative navigation (agent_0..agent_{N-1})
* ``damarl/mpe_tag`` - predator-prey (adversary_0.. = predators, agent_0.. = prey)

``env_config`` takes mpe2's arguments (``max_cycles`` default 25, ``N``, ``local_ratio``,
``num_good``, ``num_adversaries``, ...) plus:

* ``continuous_actions``: True (default; Box(0, 1) actions), False (Discrete), or a mapping
  agent id -> bool for mixed games, e.g. ``{"speaker_0": False, "listener_0": True}``. A Discrete
  agent's index is executed as the one-hot vector of the continuous game, which is exactly what
  mpe2's discrete mode executes.
* ``dt``: the world timestep in seconds (mpe2's default 0.1; the paper uses 0.1 s for
  communication and 0.2 s for navigation and predator-prey). It is also the env's ``dt``, so delays
  given in seconds resolve against it.
* ``paper_dynamics`` (default True): mpe2 integrates position *before* velocity, so an action moves
  an agent only one step later - a hidden one-step position lag that the original MPE used by the
  paper does not have. With ``paper_dynamics`` the original order (damp, add force, clip speed,
  then move) is restored on this instance's world.
* ``fast_step`` (default True): step with :class:`~rllib_damarl.envs.mpe_step.MPEStep`, mpe2's step
  computed on Python floats (bit-identical observations, rewards and world states, about 10x
  faster), wherever it supports the configuration (:func:`~rllib_damarl.envs.mpe_step.unsupported`
  names what it does not: partial observability, curriculum, ``terminate_on_success``,
  ``benchmark_data``, ``render_mode="human"``); elsewhere, and with False, mpe2 steps itself.
  ``env.fast_step`` says which one steps.

Agents are always ordered by sorted id (never set order), so joint vectors are deterministic.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.utils.annotations import override

from rllib_damarl.delays.spaces import seed_action_spaces
from rllib_damarl.envs.mpe_step import MPEStep, unsupported

SCENARIOS = {
    "speaker_listener": "mpe2.simple_speaker_listener.simple_speaker_listener",
    "spread": "mpe2.simple_spread.simple_spread",
    "tag": "mpe2.simple_tag.simple_tag",
}


def _paper_integrate_state(self, p_force):
    """The original MPE's semi-implicit Euler step: damp, add force, clip speed, then move."""
    for i, entity in enumerate(self.entities):
        if not entity.movable:
            continue
        entity.state.p_vel = entity.state.p_vel * (1 - self.damping)
        if p_force[i] is not None:
            entity.state.p_vel += (p_force[i] / entity.mass) * self.dt
        if entity.max_speed is not None:
            speed = np.sqrt(np.square(entity.state.p_vel[0]) + np.square(entity.state.p_vel[1]))
            if speed > entity.max_speed:
                entity.state.p_vel = entity.state.p_vel / speed * entity.max_speed
        entity.state.p_pos += entity.state.p_vel * self.dt


class MPEEnv(MultiAgentEnv):
    """One mpe2 scenario (parallel API) as a MultiAgentEnv; see the module docstring."""

    def __init__(
        self,
        scenario: str,
        *,
        max_cycles: int = 25,
        continuous_actions: bool | Mapping[str, bool] = True,
        dt: float | None = None,
        paper_dynamics: bool = True,
        fast_step: bool = True,
        render_mode: str | None = None,
        **scenario_kwargs: Any,
    ):
        super().__init__()
        if scenario not in SCENARIOS:
            raise ValueError(f"unknown MPE scenario {scenario!r}; choose from {sorted(SCENARIOS)}")
        module = importlib.import_module(SCENARIOS[scenario])
        allowed = set(inspect.signature(module.raw_env.__init__).parameters) - {"self"}
        unknown = set(scenario_kwargs) - allowed
        if unknown:
            raise ValueError(
                f"unknown env_config keys {sorted(unknown)} for damarl/mpe_{scenario}; mpe2 takes "
                f"{sorted(allowed - {'continuous_actions', 'render_mode', 'max_cycles'})} plus "
                "max_cycles, continuous_actions, dt, paper_dynamics, fast_step, render_mode"
            )
        if not isinstance(max_cycles, int) or max_cycles < 1:
            raise ValueError(f"max_cycles must be a positive int, got {max_cycles!r}")
        self.scenario = scenario
        self.par_env = module.parallel_env(
            max_cycles=max_cycles, continuous_actions=True, render_mode=render_mode, **scenario_kwargs
        )
        self.raw_env = self.par_env.unwrapped
        self.world = self.raw_env.world
        if dt is not None:
            if not isinstance(dt, (int, float)) or dt <= 0:
                raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
            self.world.dt = float(dt)
        self.dt = float(self.world.dt)
        self.max_episode_steps = max_cycles  # the delayed world checks delays against it
        self.paper_dynamics = bool(paper_dynamics)
        if self.paper_dynamics:
            # a partial, not a bound method: a world pickles (checkpoints of envs mid-episode)
            self.world.integrate_state = functools.partial(_paper_integrate_state, self.world)
        self._mpe_step = (
            MPEStep(self.raw_env, self.paper_dynamics) if fast_step and unsupported(self.raw_env) is None else None
        )
        self.fast_step = self._mpe_step is not None

        self.possible_agents = sorted(self.par_env.possible_agents)
        self.agents = []
        box_spaces = {a: self.par_env.action_space(a) for a in self.possible_agents}
        if isinstance(continuous_actions, Mapping):
            bad = set(continuous_actions) - set(self.possible_agents)
            if bad:
                raise ValueError(
                    f"continuous_actions names unknown agents {sorted(bad)}; agents: {self.possible_agents}"
                )
            continuous = {a: bool(continuous_actions.get(a, True)) for a in self.possible_agents}
        else:
            continuous = {a: bool(continuous_actions) for a in self.possible_agents}
        self._discrete = {a for a, c in continuous.items() if not c}
        self._box = box_spaces
        self.action_spaces = {
            a: gym.spaces.Discrete(int(np.prod(box_spaces[a].shape))) if a in self._discrete else box_spaces[a]
            for a in self.possible_agents
        }
        self.observation_spaces = {a: self.par_env.observation_space(a) for a in self.possible_agents}
        self._adversaries = [a for a in self.world.agents if getattr(a, "adversary", False)]
        self._prey = [a for a in self.world.agents if not getattr(a, "adversary", False)]
        self.episode_touches = 0
        self._was_reset = False  # step() before the first reset() is a clear error

    def _to_env_action(self, aid: str, a: Any) -> np.ndarray:
        space = self._box[aid]
        if aid in self._discrete:
            v = np.zeros(space.shape, np.float32)
            v[int(a)] = 1.0
            return v
        return np.clip(np.asarray(a, np.float32), space.low, space.high)

    @override(MultiAgentEnv)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed_action_spaces(self.action_spaces, self.possible_agents, seed)
        obs, infos = self.par_env.reset(seed=seed, options=options)
        if self._mpe_step is not None:
            self._mpe_step.load()
        self.agents = sorted(obs)
        self.episode_touches = 0
        self._was_reset = True
        return {a: obs[a] for a in self.agents}, {a: dict(infos.get(a, {})) for a in self.agents}

    @override(MultiAgentEnv)
    def step(self, action_dict: Mapping[str, Any]):
        actions = {a: self._to_env_action(a, u) for a, u in action_dict.items()}
        obs, rew, term, trunc, infos = self._fast_cycle(actions) if self.fast_step else self._cycle(actions)
        if self.scenario == "tag":
            self.episode_touches += self.touches()
        order = sorted(obs)
        term_out = {a: bool(term[a]) for a in order}
        trunc_out = {a: bool(trunc[a]) for a in order}
        term_out["__all__"] = all(term_out[a] for a in order)
        trunc_out["__all__"] = all(trunc_out[a] for a in order)
        self.agents = [a for a in order if not (term_out[a] or trunc_out[a])]
        return (
            {a: obs[a] for a in order},
            {a: float(rew[a]) for a in order},
            term_out,
            trunc_out,
            {a: dict(infos.get(a, {})) for a in order},
        )

    def _cycle(self, actions: Mapping[str, np.ndarray]):
        """One step of every agent, as pettingzoo's ``aec_to_parallel`` wrapper steps it.

        The same calls on the same AEC env in the same order (one ``step`` per agent in mpe2's
        agent order, then ``step(None)`` for each agent the step ended), so mpe2 alone decides
        physics, rewards, termination and truncation; only the wrapper layers whose work is already
        done here are skipped: the parallel wrapper's ``last()`` per agent (an observation computed
        and thrown away), ``OrderEnforcingWrapper``'s attribute forwarding, and
        ``ClipOutOfBoundsWrapper``'s range check (:meth:`_to_env_action` has clipped every action).
        ``tests/test_mpe_envs.py`` checks it against ``par_env.step`` bit for bit. About 2x faster.
        """
        raw = self.raw_env
        if not self._was_reset:
            raise RuntimeError("step() called before reset()")
        stepping = list(raw.agents)
        for aid in stepping:
            raw.step(actions[aid])  # a KeyError names an agent without an action, as before
        obs = {aid: raw.observe(aid) for aid in raw.agents}
        rewards = {aid: raw.rewards[aid] for aid in stepping}
        term, trunc, infos = dict(raw.terminations), dict(raw.truncations), dict(raw.infos)
        while raw.agents and (raw.terminations[raw.agent_selection] or raw.truncations[raw.agent_selection]):
            raw.step(None)
        return obs, rewards, term, trunc, infos

    def _fast_cycle(self, actions: Mapping[str, np.ndarray]):
        """One step of every agent by :class:`MPEStep` (the outputs of :meth:`_cycle`, bit for bit;
        after the episode's end, nothing, as mpe2 returns it)."""
        if not self._was_reset:
            raise RuntimeError("step() called before reset()")
        if not self.agents:
            return {}, {}, {}, {}, {}
        obs, rewards, truncated = self._mpe_step.step(actions)
        names = self._mpe_step.names
        return (obs, rewards, dict.fromkeys(names, False), dict.fromkeys(names, truncated), {aid: {} for aid in names})

    def touches(self) -> int:
        """Predator-prey contacts in the current state (sum over predator-prey pairs)."""
        if self.fast_step:
            return sum(self._mpe_step.contacts().values())
        count = 0
        for adv in self._adversaries:
            for prey in self._prey:
                delta = adv.state.p_pos - prey.state.p_pos
                if np.sqrt(np.sum(np.square(delta))) < adv.size + prey.size:
                    count += 1
        return count

    def episode_metrics(self) -> dict[str, float]:
        """Task metrics of the episode so far (logged by :class:`~rllib_damarl.EpisodeMetrics`)."""
        if self.scenario == "tag":
            return {"touches_per_episode": float(self.episode_touches)}
        return {}

    @override(MultiAgentEnv)
    def render(self):
        return self.par_env.render()

    @override(MultiAgentEnv)
    def close(self):
        self.par_env.close()


def make_creator(scenario: str):
    """The env creator registered as ``damarl/mpe_<scenario>``."""

    def creator(env_config: Mapping[str, Any] | None = None) -> MPEEnv:
        return MPEEnv(scenario, **dict(env_config or {}))

    creator.__name__ = f"make_mpe_{scenario}"
    return creator
