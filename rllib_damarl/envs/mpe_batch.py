"""Many mpe2 worlds stepped at once: :class:`MPEStep`'s arithmetic on numpy arrays over envs x entities.

:class:`MPEBatch` holds E worlds of one scenario and configuration (the sub-envs of an env runner)
as arrays ``(E, entities)`` and steps them all with one call, each operation vectorized over the
envs (and, where mpe2's order allows, over entities or entity pairs). It computes what
:class:`~rllib_damarl.envs.mpe_step.MPEStep` computes per env, in the same order of floating-point
operations, so its observations (float32), rewards and world states are bit-identical
(``tests/test_mpe_batch.py``, over seeds and all three scenarios):

* additions, products, quotients and square roots are IEEE-754 correctly rounded elementwise,
  vectorized or not; every expression keeps MPEStep's operand order (``cf * dx / dist * pen``
  left to right);
* each entity's contact forces are summed in mpe2's pair order (its ``k``-th contribution is added
  in the ``k``-th of a few vectorized passes; entities with fewer partners add ``+0.0``, which leaves
  a sum that is never ``-0.0`` unchanged);
* ``logaddexp`` is numpy's ufunc (``npy_logaddexp`` per element, as MPEStep's scalar copy of it),
  and predator-prey's ``np.exp`` boundary penalty is called per element, as mpe2 calls it.

Resets stay each env's own (mpe2's random draws); :meth:`load` then reads env i's new world, and
:meth:`write_back` writes env i's state into its mpe2 world and MPEStep (for rendering, callbacks
and checkpoints of the sub-envs). Supported: what MPEStep supports, where every movable entity is
an agent (the three paper scenarios); :func:`batch_unsupported` says why not.
"""

from __future__ import annotations

import numpy as np

from rllib_damarl.envs.mpe_step import MPEStep


def batch_unsupported(steps: list[MPEStep]) -> str | None:
    """Why :class:`MPEBatch` cannot step these worlds together (None: it can)."""
    if not steps:
        return "no envs"
    first = steps[0]
    movable_non_agents = [i for i, m in enumerate(first.movable) if m and i >= len(first.agents)]
    if movable_non_agents:
        return "movable entities that are not agents"
    key = _layout(first)
    if any(_layout(s) != key for s in steps[1:]):
        return "sub-envs of different scenarios or settings"
    return None


def _layout(s: MPEStep) -> tuple:
    w = s.world
    return (
        s.kind,
        s.paper_dynamics,
        tuple(s.names),
        tuple(s.movable),
        tuple(s.sizes),
        tuple(s.masses),
        tuple(s.max_speeds),
        tuple(s.sensitivity),
        tuple(s.pairs),
        tuple(a.silent for a in s.agents),
        tuple(bool(e.collide) for e in s.entities),
        tuple(bool(getattr(a, "adversary", False)) for a in s.agents),
        w.dt,
        w.damping,
        w.contact_margin,
        w.contact_force,
        w.dim_c,
        s.raw.max_cycles,
        getattr(s.raw, "local_ratio", None),
    )


class MPEBatch:
    """E mpe2 worlds of one scenario, stepped together (see the module docstring)."""

    def __init__(self, steps: list[MPEStep]):
        why = batch_unsupported(steps)
        if why is not None:
            raise ValueError(f"MPEBatch cannot step these envs together: {why}")
        self.steps = steps
        s = steps[0]
        self.kind, self.names, self.n_agents = s.kind, list(s.names), len(s.agents)
        self.n = len(s.entities)
        self.E = len(steps)
        w = s.world
        self.dt, self.keep = w.dt, 1 - w.damping
        self.margin, self.contact_force = w.contact_margin, w.contact_force
        self.paper_dynamics = s.paper_dynamics
        self.max_cycles = s.raw.max_cycles
        self.sizes = np.asarray(s.sizes)
        self.movable_agents = [i for i in range(self.n_agents) if s.movable[i]]
        mv = np.asarray(self.movable_agents, int)
        self.mv = mv
        self.mass = np.asarray([s.masses[i] for i in mv], float)
        self.top = np.asarray([np.nan if s.max_speeds[i] is None else s.max_speeds[i] for i in mv], float)
        self.has_top = ~np.isnan(self.top)
        self.sens = np.asarray([s.sensitivity[i] for i in mv], float)
        self.silent = [a.silent for a in s.agents]
        self.dim_c = w.dim_c
        self.local_ratio = getattr(s.raw, "local_ratio", None)
        self.adversary = [bool(getattr(a, "adversary", False)) for a in s.agents]
        # pairs in mpe2's order; per movable agent its contributions in that order: (pair, sign)
        self.pair_a = np.asarray([a for a, _ in s.pairs], int)
        self.pair_b = np.asarray([b for _, b in s.pairs], int)
        self.pair_size = self.sizes[self.pair_a] + self.sizes[self.pair_b] if s.pairs else np.zeros(0)
        contributions = {i: [] for i in mv}
        for p, (a, b) in enumerate(s.pairs):
            if s.movable[a]:
                contributions[a].append((p, 1.0))
            if s.movable[b]:
                contributions[b].append((p, -1.0))
        depth = max((len(c) for c in contributions.values()), default=0)
        dummy = len(s.pairs)  # a zero column
        self.contrib_pair = np.full((depth, len(mv)), dummy, int)
        self.contrib_sign = np.ones((depth, len(mv)))
        for col, i in enumerate(mv):
            for k, (p, sign) in enumerate(contributions[i]):
                self.contrib_pair[k, col], self.contrib_sign[k, col] = p, sign
        E, n = self.E, self.n
        self.px, self.py = np.zeros((E, n)), np.zeros((E, n))
        self.vx, self.vy = np.zeros((E, n)), np.zeros((E, n))
        self.t = np.zeros(E, int)
        self._distances: np.ndarray | None = None
        self.messages = {i: np.zeros((E, self.dim_c)) for i in range(self.n_agents)}
        self.goal = np.zeros((E, 2), int)  # speaker-listener: (goal_a, goal_b) entity indices
        self.speaker_obs = None
        for i in range(E):
            self.load(i)

    # -- worlds in and out --------------------------------------------------------------------------
    def load(self, i: int) -> None:
        """Reads env i's world (after its reset) through its MPEStep."""
        s = self.steps[i]
        self.px[i], self.py[i], self.vx[i], self.vy[i] = s.px, s.py, s.vx, s.vy
        self._distances = None
        self.t[i] = s.t
        for j, agent in enumerate(s.agents):
            c = agent.state.c
            if self.messages[j].dtype != np.asarray(c).dtype:
                self.messages[j] = self.messages[j].astype(np.asarray(c).dtype)
            self.messages[j][i] = c
        if self.kind == "simple_speaker_listener":
            speaker = s.agents[0]
            self.goal[i] = (s.entities.index(speaker.goal_a), s.entities.index(speaker.goal_b))
            if self.speaker_obs is None:
                self.speaker_obs = np.zeros((self.E, s.world.dim_color), np.float32)
            color = speaker.goal_b.color if speaker._goal_b is not None else np.zeros(s.world.dim_color)
            self.speaker_obs[i] = color.astype(np.float32)

    def write_back(self, i: int) -> None:
        """Env i's state into its MPEStep and mpe2 world, as MPEStep leaves them after a step."""
        s = self.steps[i]
        s.px, s.py = self.px[i].tolist(), self.py[i].tolist()
        s.vx, s.vy = self.vx[i].tolist(), self.vy[i].tolist()
        s.t = int(self.t[i])
        s._write_back()
        for j, agent in enumerate(s.agents):
            agent.state.c = s.zeros_c.copy() if agent.silent else self.messages[j][i].copy()

    # -- the step -------------------------------------------------------------------------------------
    def step(self, actions: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
        """Every agent's env action ``(E, action width)`` (mpe2's continuous layout, float32), in
        agent order -> (per agent observations ``(E, obs width)`` float32, per agent rewards
        ``(E,)``, truncated ``(E,)``)."""
        fx, fy = self._action_forces(actions)
        self._contact_forces(fx, fy)
        self._integrate(fx, fy)
        self.t += 1
        self._distances = None  # of the new positions, computed when first asked for
        rewards, observations = _SCENARIOS[self.kind]
        return observations(self), rewards(self), self.t >= self.max_cycles

    def _action_forces(self, actions: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(E, movable agents) forces from the actions; sets the messages."""
        E = self.E
        fx, fy = np.empty((E, len(self.mv))), np.empty((E, len(self.mv)))
        for col, i in enumerate(self.mv):
            a = actions[i]
            d = a[:, 2:5:2] - a[:, 1:4:2]  # float32, as mpe2 subtracts the float32 entries
            s = self.sens[col]
            fx[:, col] = (0.0 + d[:, 0].astype(np.float64)) * s + 0.0
            fy[:, col] = (0.0 + d[:, 1].astype(np.float64)) * s + 0.0
        for i in range(self.n_agents):
            if self.silent[i]:
                continue
            message = actions[i][:, 5:] if i in self.movable_agents else actions[i]
            self.messages[i] = message + 0.0
        return fx, fy

    def _contact_forces(self, fx: np.ndarray, fy: np.ndarray) -> None:
        if not len(self.pair_a):
            return
        dx = self.px[:, self.pair_a] - self.px[:, self.pair_b]  # (E, pairs)
        dy = self.py[:, self.pair_a] - self.py[:, self.pair_b]
        dist = np.sqrt(dx * dx + dy * dy)
        k = self.margin
        penetration = np.logaddexp(0.0, -(dist - self.pair_size) / k) * k
        with np.errstate(divide="ignore", invalid="ignore"):
            px_f = self.contact_force * dx / dist * penetration
            py_f = self.contact_force * dy / dist * penetration
        zero = np.zeros((self.E, 1))
        px_f, py_f = np.concatenate([px_f, zero], axis=1), np.concatenate([py_f, zero], axis=1)
        for pair, sign in zip(self.contrib_pair, self.contrib_sign):  # the k-th contribution of each entity
            fx += sign * px_f[:, pair]
            fy += sign * py_f[:, pair]

    def _integrate(self, fx: np.ndarray, fy: np.ndarray) -> None:
        mv, dt = self.mv, self.dt
        px, py, vx, vy = self.px[:, mv], self.py[:, mv], self.vx[:, mv], self.vy[:, mv]
        if not self.paper_dynamics:
            px = px + vx * dt
            py = py + vy * dt
        x, y = vx * self.keep, vy * self.keep
        x, y = x + (fx / self.mass) * dt, y + (fy / self.mass) * dt
        if self.has_top.any():
            speed = np.sqrt(x * x + y * y)
            fast = (speed > self.top) & self.has_top
            if fast.any():
                with np.errstate(divide="ignore", invalid="ignore"):
                    x = np.where(fast, x / speed * self.top, x)
                    y = np.where(fast, y / speed * self.top, y)
        self.vx[:, mv], self.vy[:, mv] = x, y
        if self.paper_dynamics:
            px = px + x * dt
            py = py + y * dt
        self.px[:, mv], self.py[:, mv] = px, py

    def _dist(self, a: int, b: int) -> np.ndarray:
        """|p_a - p_b| per env: (E,). From one (E, n, n) matrix per step (``dx * dx`` is the same
        float whichever entity comes first)."""
        if self._distances is None:
            dx = self.px[:, :, None] - self.px[:, None, :]
            dy = self.py[:, :, None] - self.py[:, None, :]
            self._distances = np.sqrt(dx * dx + dy * dy)
        return self._distances[:, a, b]

    # -- scenarios -------------------------------------------------------------------------------------
    def _spread_rewards(self) -> list[np.ndarray]:
        n_agents, lr = self.n_agents, self.local_ratio
        shared = np.zeros(self.E)
        for lm in range(n_agents, self.n):
            shared = shared - np.min(np.stack([self._dist(a, lm) for a in range(n_agents)]), axis=0)
        out = []
        for i in range(n_agents):
            own = np.zeros(self.E)
            if self.steps[0].agents[i].collide:
                for j in range(n_agents):
                    if j != i:
                        own = own - 1.0 * (self._dist(j, i) < self.sizes[j] + self.sizes[i])
            out.append(shared * (1 - lr) + own * lr)
        return out

    def _own_and_relative(self, i: int) -> list[np.ndarray]:
        """``[v_i, p_i, p_landmark - p_i for each landmark, p_j - p_i for each other agent j]``:
        blocks of columns ``(E, width)``."""
        x, y = self.px[:, i : i + 1], self.py[:, i : i + 1]
        others = [j for j in range(self.n) if j >= self.n_agents] + [j for j in range(self.n_agents) if j != i]
        return [
            self.vx[:, i : i + 1],
            self.vy[:, i : i + 1],
            x,
            y,
            _pairs(self.px[:, others] - x, self.py[:, others] - y),
        ]

    def _message_columns(self, i: int) -> list[np.ndarray]:
        """The other agents' messages, blocks ``(E, dim_c)`` (zeros for silent agents)."""
        return [
            np.zeros((self.E, self.dim_c)) if self.silent[j] else self.messages[j]
            for j in range(self.n_agents)
            if j != i
        ]

    def _spread_observations(self) -> list[np.ndarray]:
        return [_float32(self._own_and_relative(i) + self._message_columns(i)) for i in range(self.n_agents)]

    def contacts(self) -> dict[tuple[int, int], np.ndarray]:
        """simple_tag's ``is_collision`` per (prey, predator) pair of agent indices, per env."""
        adv = self.adversary
        return {
            (g, p): self._dist(g, p) < self.sizes[g] + self.sizes[p]
            for g in range(self.n_agents)
            if not adv[g]
            for p in range(self.n_agents)
            if adv[p]
        }

    def touches(self) -> np.ndarray:
        """Predator-prey contacts per env (MPEEnv.touches)."""
        return sum((hit.astype(int) for hit in self.contacts().values()), np.zeros(self.E, int))

    def _tag_rewards(self) -> list[np.ndarray]:
        touch = self.contacts()
        predators = [i for i in range(self.n_agents) if self.adversary[i]]
        predator_reward = 10.0 * sum((hit.astype(int) for hit in touch.values()), np.zeros(self.E, int))
        out = []
        for i in range(self.n_agents):
            if self.adversary[i]:
                out.append(predator_reward.astype(float))
                continue
            rew = np.zeros(self.E)
            for p in predators:
                rew = rew - 10.0 * touch[(i, p)]
            for x in (np.abs(self.px[:, i]), np.abs(self.py[:, i])):
                rew = rew - _bound(x)
            out.append(rew)
        return out

    def _tag_observations(self) -> list[np.ndarray]:
        out = []
        for i in range(self.n_agents):
            prey = [j for j in range(self.n_agents) if j != i and not self.adversary[j]]
            out.append(_float32(self._own_and_relative(i) + [_pairs(self.vx[:, prey], self.vy[:, prey])]))
        return out

    def _speaker_listener_rewards(self) -> list[np.ndarray]:
        rows = np.arange(self.E)
        a, b = self.goal[:, 0], self.goal[:, 1]
        dx, dy = self.px[rows, a] - self.px[rows, b], self.py[rows, a] - self.py[rows, b]
        reward = -(dx * dx + dy * dy)
        return [reward] * self.n_agents

    def _speaker_listener_observations(self) -> list[np.ndarray]:
        out = []
        for i in range(self.n_agents):
            if i not in self.movable_agents:  # the speaker: its goal's colour
                out.append(self.speaker_obs.copy())
                continue
            x, y = self.px[:, i : i + 1], self.py[:, i : i + 1]
            landmarks = list(range(self.n_agents, self.n))
            rel = _pairs(self.px[:, landmarks] - x, self.py[:, landmarks] - y)
            out.append(_float32([self.vx[:, i : i + 1], self.vy[:, i : i + 1], rel] + self._message_columns(i)))
        return out


def _float32(blocks: list[np.ndarray]) -> np.ndarray:
    """The column blocks ``(E, w)`` side by side as float32: each float64 value rounded to float32,
    as ``np.array(list, float32)`` rounds it."""
    return np.concatenate(blocks, axis=1, dtype=np.float32)


def _pairs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(E, m)`` x and y columns interleaved: ``(E, 2m)`` as ``[x_0, y_0, x_1, y_1, ...]``."""
    return np.stack([x, y], axis=2).reshape(len(x), -1)


def _bound(x: np.ndarray) -> np.ndarray:
    """simple_tag's boundary penalty per env (``np.exp`` called per element, as mpe2 calls it)."""
    out = np.where(x < 0.9, 0.0, (x - 0.9) * 10)
    for e in np.flatnonzero(x >= 1.0):
        out[e] = min(np.exp(2 * float(x[e]) - 2), 10)
    return out


_SCENARIOS = {
    "simple_spread": (MPEBatch._spread_rewards, MPEBatch._spread_observations),
    "simple_tag": (MPEBatch._tag_rewards, MPEBatch._tag_observations),
    "simple_speaker_listener": (MPEBatch._speaker_listener_rewards, MPEBatch._speaker_listener_observations),
}
