"""The joint value input of DAMA-PPO's centralized critic, built by a learner connector piece.

For a row of agent i (policy p, centralized) at env step e, the value function's input is

    joint_i(e) = [x_i(e), x_j1(e), ..., x_j(N-1)(e), present_j1(e), ..., present_j(N-1)(e)]

with x the (delay-augmented) observations as the episode stores them, the row's own agent first and
the other agents j1..j(N-1) in game order (agent ids sorted). ``present_j(e)`` is 1.0 where agent j
has an observation at env step e and 0.0 where it has none (it had not entered the episode yet, had
already left it, or the env did not ask it to act at that step); there ``x_j(e)`` is all zeros. The
row's own agent always has an observation at its own rows, so it has no flag. On MPE every agent
observes at every step: every flag is 1.

"Own agent first" is how a value function shared by several agents (one policy, parameter sharing)
knows whose row it values, as DAMA-DDPG's critic does. Every centralized policy's input has the same
width, ``sum of all agents' observation widths + N - 1``.

The bootstrap row that RLlib's ``AddOneTsToEpisodesAndTruncate`` appends to each agent's episode
chunk repeats the agent's last observation, so its joint input is the joint observation at the env
step of that last observation: GAE bootstraps from the central value there.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

import numpy as np
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.env.single_agent_episode import SingleAgentEpisode
from ray.rllib.utils.annotations import override

JOINT_OBS = "joint_obs"  # the batch column of a centralized critic's input rows

_SKIP = MultiAgentEpisode.SKIP_ENV_TS_TAG


def joint_obs_dim(widths: Sequence[int]) -> int:
    """The width of every joint value input: all agents' observations, plus a presence flag for
    each agent other than the row's own."""
    return int(sum(widths)) + max(len(widths) - 1, 0)


class EnvStepTable:
    """One multi-agent episode (chunk) as env step -> each agent's observation (or none).

    Env steps count from the chunk's start (0 is the observation the chunk starts from; negative
    ones are in its lookback buffer). Built from the episode's own env-step -> agent-step mapping.
    """

    def __init__(self, episode: MultiAgentEpisode, layout: Sequence[tuple[Any, Any, int]]):
        self.layout = [(aid, pid, int(width)) for aid, pid, width in layout]
        self.obs: dict[Any, dict[int, np.ndarray]] = {}  # agent -> env step -> observation
        self.row_env_step: dict[Any, dict[int, int]] = {}  # agent -> its episode's step -> env step
        for aid, _, width in self.layout:
            self.obs[aid], self.row_env_step[aid] = self._agent(episode, aid, width)

    @staticmethod
    def _agent(episode: MultiAgentEpisode, aid: Any, width: int) -> tuple[dict, dict]:
        mapping = episode.env_t_to_agent_t.get(aid)  # (not [aid]: a defaultdict)
        sa_episode = episode.agent_episodes.get(aid)
        if mapping is None or sa_episode is None:
            return {}, {}
        start = episode.agent_t_started[aid]
        pairs = [(pos - mapping.lookback, int(t) - start) for pos, t in enumerate(mapping.data) if t != _SKIP]
        if not pairs:
            return {}, {}
        # The chunk's own steps in one call; steps in the lookback buffer (only agents that did not
        # observe at the chunk's first step have rows there) one by one, where the buffer holds them.
        inside = [(e, t) for e, t in pairs if t >= 0]
        obs = {}
        if inside:
            rows = sa_episode.get_observations(indices=[t for _, t in inside])
            rows = np.asarray(rows, dtype=np.float32).reshape(len(inside), -1)
            obs = dict(zip((e for e, _ in inside), rows))
        for e, t in pairs:
            if t < 0:
                try:
                    obs[e] = np.asarray(sa_episode.get_observations(t, neg_index_as_lookback=True), np.float32).ravel()
                except IndexError:
                    continue
        for e, row in obs.items():
            if row.shape[0] != width:
                raise ValueError(
                    f"DAMA-PPO: agent {aid!r} has observations of width {row.shape[0]} (env step {e}), its "
                    f"policy's observation space has {width}"
                )
        return obs, {t: e for e, t in pairs if e in obs}

    def joint_rows(self, agent_id: Any, num_rows: int) -> np.ndarray:
        """The joint value input of rows 0..num_rows-1 of ``agent_id``'s episode, (num_rows, width)."""
        if agent_id not in self.obs:
            raise ValueError(
                f"DAMA-PPO: agent {agent_id!r} is not one of the game's agents "
                f"{[a for a, _, _ in self.layout]} (the env's possible_agents when the config was built)"
            )
        steps = self.row_env_step[agent_id]
        missing = [r for r in range(num_rows) if r not in steps]
        if missing:
            raise RuntimeError(
                f"DAMA-PPO: agent {agent_id!r}'s episode rows {missing[:5]} have no env step in the "
                "multi-agent episode's mapping"
            )
        env_steps = [steps[r] for r in range(num_rows)]
        own = self.obs[agent_id]
        parts = [np.stack([own[e] for e in env_steps])]
        flags = []
        for aid, _, width in self.layout:
            if aid == agent_id:
                continue
            theirs = self.obs[aid]
            zeros = np.zeros(width, np.float32)
            parts.append(np.stack([theirs.get(e, zeros) for e in env_steps]))
            flags.append(np.array([e in theirs for e in env_steps], np.float32))
        if flags:
            parts.append(np.stack(flags, axis=1))
        return np.concatenate(parts, axis=1)


class JointObservations(ConnectorV2):
    """Learner connector piece: adds the :data:`JOINT_OBS` column (see the module docstring) to
    every row of the centralized policies, from the multi-agent episodes.

    DAMA-PPO's learner places it right after RLlib's ``AddObservationsFromEpisodesToBatch``, so it
    runs after ``AddOneTsToEpisodesAndTruncate`` (the bootstrap rows) and before the agent-to-module
    mapping, batching and RLlib's ``GeneralAdvantageEstimation``, whose value forward pass (the
    module's ``compute_values``) then reads the joint column: GAE runs on the central values.
    Each row carries its own joint input, so PPO's minibatch shuffling keeps it with its row.

    Args:
        layout: ``(agent id, policy id, observation width)`` of every agent of the game, in game
            order (agent ids sorted).
        centralized: the policies (module ids) whose rows get the column.
    """

    def __init__(
        self,
        input_observation_space=None,
        input_action_space=None,
        *,
        layout: Sequence[tuple[Any, Any, int]],
        centralized: Collection[Any],
        **kwargs,
    ):
        super().__init__(input_observation_space, input_action_space, **kwargs)
        self.layout = [(aid, pid, int(width)) for aid, pid, width in layout]
        self.centralized = set(centralized)

    @override(ConnectorV2)
    def __call__(self, *, rl_module, batch: dict[str, Any], episodes: list, **kwargs) -> Any:
        if not episodes or not isinstance(episodes[0], MultiAgentEpisode):
            return batch
        added: dict[str, Any] = {}
        # The same walk as AddObservationsFromEpisodesToBatch's (every agent of every episode, in
        # order), so that the rows of each (episode, agent, module) key line up with its OBS rows.
        for episode in episodes:
            table = None
            for agent_id in episode.agent_ids:
                sa_episode: SingleAgentEpisode = episode.agent_episodes[agent_id]
                if sa_episode.module_id not in self.centralized:
                    continue
                table = table or EnvStepTable(episode, self.layout)
                rows = table.joint_rows(agent_id, len(sa_episode))
                self.add_n_batch_items(added, JOINT_OBS, list(rows), len(sa_episode), sa_episode)
        if JOINT_OBS in added:
            column = added[JOINT_OBS]
            # Keys in the OBS column's order: the agent-to-module mapping concatenates each column's
            # rows key by key.
            order = [k for k in batch.get(Columns.OBS, {}) if k in column] or list(column)
            batch[JOINT_OBS] = {k: column[k] for k in order}
        return batch
