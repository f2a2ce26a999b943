"""mpe2's step for the paper's three scenarios, on Python floats: the same numbers, about 10x faster.

mpe2 steps a world of 4-6 entities with dozens of numpy calls on 2-element arrays per entity pair
(collision forces), per entity (integration) and per agent (rewards, observations); each call
costs about a microsecond, so one step of cooperative navigation takes about 1 ms, more than the
rest of DAMA-DDPG's sampling and updates per env step. :class:`MPEStep` computes the same step
with scalar float arithmetic, which IEEE-754 defines exactly as numpy's float64 ufuncs compute it:
every operation is the one mpe2 performs, in mpe2's order (``a * b / c * d`` stays left to right,
forces accumulate in mpe2's pair order, float32 action differences stay float32), and the two
transcendental functions are computed as numpy computes them (``logaddexp`` through the same
``exp``/``log1p`` formula as numpy's ``npy_logaddexp``, tested against ``np.logaddexp``; ``exp``
by ``np.exp`` itself, whose vectorized kernel differs from libm's). So observations (float32),
rewards and the world state are bit-identical to mpe2's (``tests/test_mpe_step.py`` compares them
step by step with mpe2's own step). Resets stay mpe2's (its random draws, once per episode).

One step, as mpe2 computes it (``SimpleEnv._execute_world_step`` and ``World.step``):

1. actions: a movable agent's force is ``u = (a[2] - a[1], a[4] - a[3]) * accel`` (5 when
   ``accel`` is None), a speaking agent's message is the rest of its action;
2. contact forces for every pair of colliding entities, ``F = contact_force * d / |d| *
   logaddexp(0, -(|d| - r_a - r_b) / margin) * margin`` (``+F`` on a, ``-F`` on b, movable only);
3. integration: the original MPE's order (damp, add the force, clip the speed, then move) with
   ``paper_dynamics``, mpe2's (move, damp, add the force, clip the speed) without;
4. messages: silent agents send zeros;
5. rewards and observations of the scenario (``spread``: the shared landmark-coverage term mixed
   with each agent's collision penalty by ``local_ratio``; ``tag``: +10 per predator-prey contact
   to every predator, -10 per contact and the boundary penalty to the prey; ``speaker_listener``:
   minus the listener's squared distance to the goal, to both).

Supported: mpe2's default observations (no ``num_*_neighbors``, no ``radius``), no curriculum, no
``terminate_on_success``, no ``benchmark_data``, no motor or message noise, no scripted agents,
and no ``render_mode="human"`` (which draws inside mpe2's step). :func:`unsupported` names what
stands in the way; :class:`~rllib_damarl.envs.mpe.MPEEnv` then steps mpe2 itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

_LOG2 = math.log(2.0)


def logaddexp0(y: float) -> float:
    """``np.logaddexp(0.0, y)``, computed as numpy's ``npy_logaddexp`` computes it."""
    if y == 0.0:
        return _LOG2
    tmp = 0.0 - y
    if tmp > 0:
        return 0.0 + math.log1p(math.exp(-tmp))
    if tmp <= 0:
        return y + math.log1p(math.exp(tmp))
    return tmp  # nan


def unsupported(raw_env) -> str | None:
    """Why :class:`MPEStep` cannot step this mpe2 env (None: it can)."""
    scenario, world = raw_env.scenario, raw_env.world
    kind = type(scenario).__module__.rsplit(".", 1)[-1]
    if kind not in _SCENARIOS:
        return f"scenario {kind!r}"
    checks = {
        "curriculum": getattr(scenario, "curriculum", False),
        "terminate_on_success": getattr(scenario, "terminate_on_success", False),
        "num_agent_neighbors": getattr(scenario, "num_agent_neighbors", None) is not None,
        "num_landmark_neighbors": getattr(scenario, "num_landmark_neighbors", None) is not None,
        "radius": getattr(scenario, "radius", None) is not None,
        "benchmark_data": raw_env.benchmark_data,
        "render_mode='human'": raw_env.render_mode == "human",
        "continuous_actions=False in mpe2": not raw_env.continuous_actions,
        "motor or message noise": any(a.u_noise or a.c_noise for a in world.agents),
        "scripted agents": any(a.action_callback is not None for a in world.agents),
        "boundary landmarks": any(getattr(lm, "boundary", False) for lm in world.landmarks),
        "a shaped or non-colliding tag agent": kind == "simple_tag" and not all(a.collide for a in world.agents),
    }
    named = [name for name, on in checks.items() if on]
    return ", ".join(named) if named else None


class MPEStep:
    """Steps one mpe2 env's world (see the module docstring); :meth:`load` after every reset."""

    def __init__(self, raw_env, paper_dynamics: bool):
        why = unsupported(raw_env)
        if why is not None:
            raise ValueError(f"MPEStep cannot step this mpe2 env: {why}")
        self.raw = raw_env
        self.world = world = raw_env.world
        self.kind = type(raw_env.scenario).__module__.rsplit(".", 1)[-1]
        self.paper_dynamics = paper_dynamics
        self.entities = world.entities
        self.agents = world.agents
        self.names = [a.name for a in world.agents]
        self.movable = [e.movable for e in self.entities]
        self.sizes = [float(e.size) for e in self.entities]
        self.masses = [e.mass for e in self.entities]
        self.max_speeds = [e.max_speed for e in self.entities]
        self.sensitivity = [5.0 if a.accel is None else a.accel for a in world.agents]
        colliding = [i for i, e in enumerate(self.entities) if e.collide]
        # the pairs mpe2 visits (a < b, both colliding) whose force reaches a movable entity
        self.pairs = [(a, b) for a in colliding for b in colliding if b > a and (self.movable[a] or self.movable[b])]
        self.zeros_c = np.zeros(world.dim_c)
        self.t = 0
        self.px: list[float] = []
        self.py: list[float] = []
        self.vx: list[float] = []
        self.vy: list[float] = []
        self.load()

    def load(self) -> None:
        """Reads the world mpe2's last reset drew (its constructor resets once, unseeded)."""
        self.t = 0
        states = [e.state for e in self.entities]
        self.px = [float(s.p_pos[0]) for s in states]
        self.py = [float(s.p_pos[1]) for s in states]
        self.vx = [float(s.p_vel[0]) for s in states]
        self.vy = [float(s.p_vel[1]) for s in states]

    # -- physics ----------------------------------------------------------------------------------
    def _forces(self, actions: Mapping[str, np.ndarray]) -> list[list[float] | None]:
        """Per entity the summed force (None: no force), as ``apply_action_force`` and
        ``apply_environment_force`` sum it; sets each agent's message (``update_agent_state``)."""
        force: list[list[float] | None] = [None] * len(self.entities)
        for i, agent in enumerate(self.agents):
            action = actions[agent.name]
            if agent.movable:
                d = action[2:5:2] - action[1:4:2]  # float32, as mpe2 subtracts the float32 entries
                s = self.sensitivity[i]
                force[i] = [(0.0 + float(d[0])) * s + 0.0, (0.0 + float(d[1])) * s + 0.0]
                message = action[5:]
            else:
                message = action
            agent.state.c = self.zeros_c.copy() if agent.silent else message + 0.0
        px, py, sizes, movable = self.px, self.py, self.sizes, self.movable
        k, cf = self.world.contact_margin, self.world.contact_force
        for a, b in self.pairs:
            dx, dy = px[a] - px[b], py[a] - py[b]
            dist = math.sqrt(dx * dx + dy * dy)
            penetration = logaddexp0(-(dist - (sizes[a] + sizes[b])) / k) * k
            if dist == 0.0:
                fx = fy = math.nan  # numpy's 0/0
            else:
                fx, fy = cf * dx / dist * penetration, cf * dy / dist * penetration
            if movable[a]:
                f = force[a] or [0.0, 0.0]
                force[a] = [fx + f[0], fy + f[1]]
            if movable[b]:
                f = force[b] or [0.0, 0.0]
                force[b] = [-fx + f[0], -fy + f[1]]
        return force

    def _integrate(self, force: list[list[float] | None]) -> None:
        px, py, vx, vy = self.px, self.py, self.vx, self.vy
        dt, keep = self.world.dt, 1 - self.world.damping
        for i, movable in enumerate(self.movable):
            if not movable:
                continue
            if not self.paper_dynamics:
                px[i] += vx[i] * dt
                py[i] += vy[i] * dt
            x, y = vx[i] * keep, vy[i] * keep
            f = force[i]
            if f is not None:
                m = self.masses[i]
                x, y = x + (f[0] / m) * dt, y + (f[1] / m) * dt
            top = self.max_speeds[i]
            if top is not None:
                speed = math.sqrt(x * x + y * y)
                if speed > top:
                    x, y = x / speed * top, y / speed * top
            vx[i], vy[i] = x, y
            if self.paper_dynamics:
                px[i] += x * dt
                py[i] += y * dt

    def _write_back(self) -> None:
        """The new state into mpe2's entities (rendering, ``touches``, ``state()`` read them)."""
        for i, e in enumerate(self.entities):
            if self.movable[i]:
                e.state.p_pos = np.array([self.px[i], self.py[i]])
                e.state.p_vel = np.array([self.vx[i], self.vy[i]])

    def _dist(self, a: int, b: int) -> float:
        dx, dy = self.px[a] - self.px[b], self.py[a] - self.py[b]
        return math.sqrt(dx * dx + dy * dy)

    # -- the step ---------------------------------------------------------------------------------
    def step(self, actions: Mapping[str, np.ndarray]) -> tuple[dict, dict, bool]:
        """Every agent's action (mpe2's continuous layout, float32) -> (observations, rewards,
        truncated); the world, its messages and the step count advance."""
        self._integrate(self._forces(actions))
        self._write_back()
        self.t += 1
        rewards, observe = _SCENARIOS[self.kind]
        rew = rewards(self)
        return {n: observe(self, i) for i, n in enumerate(self.names)}, rew, self.t >= self.raw.max_cycles

    # -- scenarios: rewards (mpe2's sums, term by term) and observations ----------------------------
    def _spread_rewards(self) -> dict[str, float]:
        n_agents, lr = len(self.agents), self.raw.local_ratio
        landmarks = range(n_agents, len(self.entities))
        shared = 0
        for lm in landmarks:
            shared -= min(self._dist(a, lm) for a in range(n_agents))
        shared = float(shared)
        out = {}
        for i, agent in enumerate(self.agents):
            own = 0
            if agent.collide:
                for j in range(n_agents):
                    own -= 1.0 * (self._dist(j, i) < self.sizes[j] + self.sizes[i] and j != i)
            out[agent.name] = shared * (1 - lr) + float(own) * lr
        return out

    def _own_and_relative(self, i: int) -> list[float]:
        """``[v_i, p_i, p_landmark - p_i for each landmark, p_j - p_i for each other agent j]``:
        where spread's and tag's observations start."""
        px, py = self.px, self.py
        x, y = px[i], py[i]
        n_agents = len(self.agents)
        obs = [self.vx[i], self.vy[i], x, y]
        for lm in range(n_agents, len(self.entities)):
            obs += (px[lm] - x, py[lm] - y)
        for j in range(n_agents):
            if j != i:
                obs += (px[j] - x, py[j] - y)
        return obs

    def _spread_observation(self, i: int) -> np.ndarray:
        obs = self._own_and_relative(i)  # then the other agents' messages
        for j, other in enumerate(self.agents):
            if j != i:
                obs += other.state.c.tolist()
        return np.array(obs, np.float32)

    def contacts(self) -> dict[tuple[int, int], bool]:
        """simple_tag's ``is_collision`` for every (prey, predator) pair of agent indices."""
        predator = [getattr(a, "adversary", False) for a in self.agents]
        return {
            (g, p): self._dist(g, p) < self.sizes[g] + self.sizes[p]
            for g in range(len(predator))
            if not predator[g]
            for p in range(len(predator))
            if predator[p]
        }

    def _tag_rewards(self) -> dict[str, float]:
        predators = [i for i, a in enumerate(self.agents) if a.adversary]
        touch = self.contacts()
        predator_reward = float(sum(10 for hit in touch.values() if hit))
        out = {}
        for i, agent in enumerate(self.agents):
            if agent.adversary:
                out[agent.name] = predator_reward
                continue
            rew = 0
            for p in predators:
                if touch[(i, p)]:
                    rew -= 10
            for x in (abs(self.px[i]), abs(self.py[i])):
                rew -= _bound(x)
            out[agent.name] = float(rew)
        return out

    def _tag_observation(self, i: int) -> np.ndarray:
        obs = self._own_and_relative(i)  # then the other prey's velocities
        for j, other in enumerate(self.agents):
            if j != i and not other.adversary:
                obs += (self.vx[j], self.vy[j])
        return np.array(obs, np.float32)

    def _speaker_listener_rewards(self) -> dict[str, float]:
        speaker = self.agents[0]
        a, b = self.entities.index(speaker.goal_a), self.entities.index(speaker.goal_b)
        dx, dy = self.px[a] - self.px[b], self.py[a] - self.py[b]
        reward = float(-(dx * dx + dy * dy))
        return {n: reward for n in self.names}

    def _speaker_listener_observation(self, i: int) -> np.ndarray:
        agent = self.agents[i]
        if not agent.movable:  # the speaker: its goal's colour
            return (agent.goal_b.color if agent._goal_b is not None else np.zeros(self.world.dim_color)).astype(
                np.float32
            )
        x, y = self.px[i], self.py[i]
        obs = [self.vx[i], self.vy[i]]
        for lm in range(len(self.agents), len(self.entities)):
            obs += (self.px[lm] - x, self.py[lm] - y)
        for j, other in enumerate(self.agents):
            if j != i:
                obs += other.state.c.tolist()
        return np.array(obs, np.float32)


def _bound(x: float) -> float:
    """simple_tag's penalty for leaving the arena (``np.exp`` as mpe2 calls it)."""
    if x < 0.9:
        return 0
    if x < 1.0:
        return (x - 0.9) * 10
    return min(np.exp(2 * x - 2), 10)


_SCENARIOS = {
    "simple_spread": (MPEStep._spread_rewards, MPEStep._spread_observation),
    "simple_tag": (MPEStep._tag_rewards, MPEStep._tag_observation),
    "simple_speaker_listener": (MPEStep._speaker_listener_rewards, MPEStep._speaker_listener_observation),
}
