"""DAMA-PPO's env runner: RLlib's MultiAgentEnvRunner, with each sampled episode converted to numpy
once, when ``sample()`` returns, and a sampling state for checkpoints that continue bit for bit.

RLlib 2.61's ``MultiAgentEnvRunner._sample`` converts the episodes finished so far in a ``sample()``
call again after every later env step of that call (the loop over ``done_episodes_to_return`` sits
inside the stepping loop), so a call that finishes E episodes in T vector steps does about E * T / 2
conversions instead of E: on navigation (8 envs, 25-step episodes, 3,200 env steps per call) 25,088
instead of 128, about a quarter of the sampling time. The returned episodes are the same: a finished
episode gets no data after it is done, and ``to_numpy`` of the same lists gives the same arrays.
"""

from __future__ import annotations

from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.utils.annotations import override

from rllib_damarl.integration import env_state

# What RLlib's vector env carries from one vector step to the next (besides its sub-envs).
_VECTOR_ENV_STATE = ("_autoreset_envs", "_observations", "_rewards", "_terminations", "_truncations", "_infos")


class DAMAPPOEnvRunner(MultiAgentEnvRunner):
    """:class:`~ray.rllib.env.multi_agent_env_runner.MultiAgentEnvRunner` that converts each returned
    episode to numpy once (``config.episodes_to_numpy``, RLlib's default True), at the end of ``sample()``."""

    @override(MultiAgentEnvRunner)
    def sample(self, *args, **kwargs):
        to_numpy, self.episodes_to_numpy = self.episodes_to_numpy, False
        try:
            episodes = super().sample(*args, **kwargs)
        finally:
            self.episodes_to_numpy = to_numpy
        return [episode.to_numpy() for episode in episodes] if to_numpy else episodes

    # -- sampling state (checkpoints that continue bit for bit) ---------------------------------
    def get_sampling_state(self) -> bytes | None:
        """What the next ``sample()`` continues from, pickled by :func:`rllib_damarl.integration.env_state.dumps`:
        the sub-envs as they stand (the world mid-episode, the delay queues, their random generators),
        the vector env's step state (which sub-envs reset next), the episodes in progress with the
        env-to-module output for their next actions (without their ``policy_mapping_fn``: the restoring
        runner's config gives it back), and this process's global random generators (PPO samples its
        actions from torch's CPU one); None for a runner without envs.

        Raises:
            ValueError: if a sub-env cannot be pickled (it names the env).
        """
        if self.env is None:
            return None
        vector = self.env.unwrapped
        episodes = self._episodes_in_state()
        mappings = [e.agent_to_module_mapping_fn for e in episodes]
        for e in episodes:  # the config's function (often a lambda, which pickle refuses): put back on load
            e.agent_to_module_mapping_fn = None
        try:
            return env_state.dumps(
                {
                    "envs": list(vector.envs),
                    "vector": {k: getattr(vector, k) for k in _VECTOR_ENV_STATE if hasattr(vector, k)},
                    "needs_initial_reset": self._needs_initial_reset,
                    "ongoing_episodes": self._ongoing_episodes,
                    "ongoing_episodes_for_metrics": self._ongoing_episodes_for_metrics,
                    "shared_data": self._shared_data,
                    "cached_to_module": self._cached_to_module,
                    "rng": env_state.process_rng_state(),
                }
            )
        except Exception as e:  # noqa: BLE001 - pickle raises many types
            raise env_state.unpicklable_env_error(vector.envs[0], e) from e
        finally:
            for e, fn in zip(episodes, mappings):
                e.agent_to_module_mapping_fn = fn

    def _episodes_in_state(self) -> list:
        """The episodes a sampling state holds: those in progress and their earlier chunks kept for metrics."""
        chunks = [e for es in self._ongoing_episodes_for_metrics.values() for e in es]
        return [e for e in [*self._ongoing_episodes, *chunks] if e is not None]

    def set_sampling_state(self, state: bytes) -> None:
        """Replaces the sub-envs, the episodes in progress and this process's global random
        generators by a :meth:`get_sampling_state`'s: the next ``sample()`` goes on as the saved
        runner's would have."""
        saved = env_state.loads(state)
        vector = self.env.unwrapped
        if len(saved["envs"]) != self.num_envs:
            raise ValueError(
                f"the checkpoint holds {len(saved['envs'])} sub-envs, this env runner has "
                f"{self.num_envs} (num_envs_per_env_runner must match to restore the envs)"
            )
        for i, env in enumerate(saved["envs"]):
            vector.envs[i].close()
            vector.envs[i] = env
        for k, v in saved["vector"].items():
            setattr(vector, k, v)
        self._needs_initial_reset = saved["needs_initial_reset"]
        self._ongoing_episodes = saved["ongoing_episodes"]
        self._ongoing_episodes_for_metrics = saved["ongoing_episodes_for_metrics"]
        self._shared_data = saved["shared_data"]
        self._cached_to_module = saved["cached_to_module"]
        for episode in self._episodes_in_state():
            episode.agent_to_module_mapping_fn = self.config.policy_mapping_fn
        env_state.set_process_rng_state(saved["rng"])
