"""DAMA-PPO's env runner: RLlib's MultiAgentEnvRunner, with each sampled episode converted to numpy
once, when ``sample()`` returns.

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
