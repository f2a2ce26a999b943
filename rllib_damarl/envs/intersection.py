"""``damarl/intersection``: four autonomous vehicles turning left at an unsignalized intersection
(the paper's Section V-B), built on highway-env's intersection road.

* Agents ``veh_0..veh_3`` approach from south, west, north and east; every route is a left turn
  (``o{k} -> ir{k} -> il{k+1} -> o{k+1}``). Each spawns at a distance ~ N(50 m, 10 m) from the
  centre (clipped to [20 m, 90 m]) at 10 m/s; there is no other traffic.
* Action: Box(-1, 1) per agent, the longitudinal acceleration scaled to [-5, 5] m/s^2; steering
  follows the route (highway-env's lane-following controller). Speeds stay in [0, 15] m/s (no
  reversing).
* Observation (numpy, 16 floats): positions and velocities ``[x/100, y/100, vx/20, vy/20]`` of all
  four vehicles, the agent's own first, then the others in approach order. With ``observe_time``
  a 17th float follows: the fraction of the time limit still left (1 at reset, 0 at the limit).
* Reward (shared by all agents): ``success_reward`` (+1) once every vehicle has finished its left
  turn (25 m into its exit lane; arrival is sticky and an arrived vehicle leaves the road),
  ``crash_reward`` (-1) on any collision, else 0. Optional shaping (off by default):
  ``progress_reward`` times the step's gain in route progress, the mean over vehicles of the fraction
  of its route (spawn to arrival) covered; a successful episode collects exactly ``progress_reward``.
* The episode terminates on a crash or when all have arrived, and is truncated after
  ``duration`` seconds counted in policy steps (a learner bootstraps through the time-out). With a
  ``timeout_reward`` (default ``None``) the time-out is instead a terminal failure that pays it
  (the limit becomes part of the task, Pardo et al. 2018); this needs ``observe_time``, since
  without the clock the time-out is not a function of what the agents observe.
  ``policy_frequency`` (default 10 Hz: dt 0.1 s; the authors' fork used 5 Hz) sets ``dt`` so
  delays in seconds resolve to steps.
* Outcomes (success / crash / stuck) are the episode metrics ``success_rate``, ``crash_rate`` and
  ``stuck_rate`` (logged by :class:`~rllib_damarl.EpisodeMetrics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from highway_env.envs.intersection_env import IntersectionEnv as _HighwayIntersection
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.utils.annotations import override

from rllib_damarl.delays.spaces import seed_action_spaces

N_VEHICLES = 4
ACCELERATION = 5.0  # m/s^2 for action 1
EXIT_DISTANCE = 25.0  # m into the exit lane = the left turn is done
DEFAULTS = {
    "policy_frequency": 10,
    "simulation_frequency": 10,
    "duration": 20.0,
    "spawn_distance": (50.0, 10.0),
    "initial_speed": 10.0,
    "success_reward": 1.0,
    "crash_reward": -1.0,
    "progress_reward": 0.0,
    "observe_time": False,
    "timeout_reward": None,
    "render_mode": None,
}


class RouteFollowingVehicle(ControlledVehicle):
    """Longitudinal acceleration from the agent (held between decisions); steering from the route."""

    MIN_SPEED, MAX_SPEED = 0.0, 15.0

    def __init__(self, *args, sim_dt: float, **kwargs):
        super().__init__(*args, **kwargs)
        self.sim_dt = sim_dt
        self.command = 0.0

    @override(ControlledVehicle)
    def act(self, action: Any = None) -> None:
        if isinstance(action, dict):
            self.command = float(action["acceleration"])
        self.follow_road()
        steering = float(
            np.clip(self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        )
        acceleration = max(self.command, -self.speed / self.sim_dt)  # brake to a stop, never reverse
        Vehicle.act(self, {"steering": steering, "acceleration": acceleration})


class _Scene(_HighwayIntersection):
    """highway-env's intersection (road network, physics, rendering), stepped by IntersectionEnv."""

    @override(_HighwayIntersection)
    def define_spaces(self) -> None:  # spaces and vehicles are IntersectionEnv's
        self.observation_type = self.action_type = None

    @override(_HighwayIntersection)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """The empty road only; IntersectionEnv places the vehicles."""
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.time = self.steps = 0
        self.done = False
        self._make_road()
        self.controlled_vehicles = []
        return None, {}


class IntersectionEnv(MultiAgentEnv):
    def __init__(self, config: Mapping[str, Any] | None = None):
        super().__init__()
        config = dict(config or {})
        unknown = set(config) - set(DEFAULTS)
        if unknown:
            raise ValueError(
                f"unknown env_config keys {sorted(unknown)} for damarl/intersection; it takes {sorted(DEFAULTS)}"
            )
        self.cfg = {**DEFAULTS, **config}
        if self.cfg["simulation_frequency"] % self.cfg["policy_frequency"]:
            raise ValueError("simulation_frequency must be a multiple of policy_frequency")
        if self.cfg["timeout_reward"] is not None and not self.cfg["observe_time"]:
            raise ValueError(
                "timeout_reward makes the time-out a terminal failure, which needs "
                "observe_time=True (without the clock the agents cannot see it coming)"
            )
        self.dt = 1.0 / self.cfg["policy_frequency"]
        self.max_episode_steps = int(round(self.cfg["duration"] * self.cfg["policy_frequency"]))
        self.frames = self.cfg["simulation_frequency"] // self.cfg["policy_frequency"]
        self.scene = _Scene(
            render_mode=self.cfg["render_mode"],
            config={
                "simulation_frequency": self.cfg["simulation_frequency"],
                "policy_frequency": self.cfg["policy_frequency"],
                "initial_vehicle_count": 0,
                "spawn_probability": 0.0,
                "controlled_vehicles": N_VEHICLES,
                "duration": self.cfg["duration"],
                "offscreen_rendering": True,
            },
        )
        self.possible_agents = [f"veh_{i}" for i in range(N_VEHICLES)]
        self.agents = []
        obs_size = 4 * N_VEHICLES + int(bool(self.cfg["observe_time"]))
        self.observation_spaces = {
            a: gym.spaces.Box(-np.inf, np.inf, (obs_size,), np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: gym.spaces.Box(-1.0, 1.0, (1,), np.float32) for a in self.possible_agents}
        self.outcome: str | None = None

    # -- scene ------------------------------------------------------------------------------------
    def _spawn(self) -> list[RouteFollowingVehicle]:
        scene, rng = self.scene, self.scene.np_random
        mean, std = self.cfg["spawn_distance"]
        vehicles = []
        for k in range(N_VEHICLES):
            lane = scene.road.network.get_lane((f"o{k}", f"ir{k}", 0))
            distance = float(np.clip(rng.normal(mean, std), 20.0, 90.0))
            s = lane.length - (distance - 11.0)  # the inner node lies 11 m from the centre
            v = RouteFollowingVehicle(
                scene.road,
                lane.position(s, 0.0),
                heading=lane.heading_at(s),
                speed=self.cfg["initial_speed"],
                sim_dt=1.0 / self.cfg["simulation_frequency"],
            )
            v.plan_route_to(f"o{(k + 1) % N_VEHICLES}")
            v.route_length = distance - 11.0 + scene.road.network.get_lane(v.route[1]).length + EXIT_DISTANCE
            scene.road.vehicles.append(v)
            vehicles.append(v)
        return vehicles

    def _progress(self) -> float:
        """Mean over vehicles of the fraction of the route from spawn to arrival covered."""
        return float(
            np.mean(
                [
                    1.0 if done else min(d / v.route_length, 1.0)
                    for v, d, done in zip(self.vehicles, self.travelled, self.arrived)
                ]
            )
        )

    def _observe(self) -> dict[str, np.ndarray]:
        rows = np.array([[*v.position / 100.0, *v.velocity / 20.0] for v in self.vehicles], np.float32)
        for i in range(len(self.vehicles)):
            if self.arrived[i]:
                rows[i] = self._arrival_rows[i]
        obs = {a: np.roll(rows, -i, axis=0).reshape(-1) for i, a in enumerate(self.possible_agents)}
        if self.cfg["observe_time"]:
            left = np.float32(1.0 - self.t / self.max_episode_steps)
            obs = {a: np.append(o, left) for a, o in obs.items()}
        return obs

    def _has_arrived(self, v: RouteFollowingVehicle) -> bool:
        from_node, to_node, _ = v.lane_index
        return "il" in from_node and "o" in to_node and v.lane.local_coordinates(v.position)[0] >= EXIT_DISTANCE

    # -- MultiAgentEnv ----------------------------------------------------------------------------
    @override(MultiAgentEnv)
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.scene.np_random = np.random.default_rng(seed)
            seed_action_spaces(self.action_spaces, self.possible_agents, seed)
        self.scene.reset()
        self.vehicles = self._spawn()
        self.scene.controlled_vehicles = list(self.vehicles)
        self.arrived = [False] * N_VEHICLES
        self._arrival_rows = [None] * N_VEHICLES
        self.travelled = [0.0] * N_VEHICLES
        self.t, self.outcome = 0, None
        self.agents = list(self.possible_agents)
        return self._observe(), {a: {} for a in self.agents}

    @override(MultiAgentEnv)
    def step(self, action_dict: Mapping[str, Any]):
        for i, a in enumerate(self.possible_agents):
            if not self.arrived[i]:
                u = float(np.clip(np.asarray(action_dict[a]).reshape(-1)[0], -1.0, 1.0))
                self.vehicles[i].act({"acceleration": ACCELERATION * u})
        sim_dt = 1.0 / self.cfg["simulation_frequency"]
        shaping = self.cfg["progress_reward"]
        progress_before = self._progress() if shaping else 0.0
        for _ in range(self.frames):
            for i, v in enumerate(self.vehicles if shaping else ()):
                if not self.arrived[i]:
                    self.travelled[i] += v.speed * sim_dt  # Vehicle.step moves by the current speed
            self.scene.road.act()
            self.scene.road.step(sim_dt)
            self.scene.steps += 1
        self.scene.time += self.dt
        self.t += 1
        for i, v in enumerate(self.vehicles):
            if not self.arrived[i] and self._has_arrived(v):  # sticky; the vehicle leaves the road
                self.arrived[i] = True
                self._arrival_rows[i] = np.array([*v.position / 100.0, *v.velocity / 20.0], np.float32)
                self.scene.road.vehicles.remove(v)
        crashed = any(v.crashed for v in self.vehicles)
        success = all(self.arrived)
        reward = self.cfg["crash_reward"] if crashed else (self.cfg["success_reward"] if success else 0.0)
        if shaping:
            reward += shaping * (self._progress() - progress_before)
        timed_out = not (crashed or success) and self.t >= self.max_episode_steps
        terminal_timeout = timed_out and self.cfg["timeout_reward"] is not None
        if terminal_timeout:
            reward += self.cfg["timeout_reward"]
        terminated = crashed or success or terminal_timeout
        truncated = timed_out and not terminal_timeout
        if terminated or truncated:
            self.outcome = "crash" if crashed else ("success" if success else "stuck")
        obs = self._observe()
        agents = self.possible_agents
        infos = {a: {"outcome": self.outcome} for a in agents} if self.outcome else {}
        self.agents = [] if (terminated or truncated) else list(agents)
        return (
            obs,
            {a: reward for a in agents},
            {**{a: terminated for a in agents}, "__all__": terminated},
            {**{a: truncated for a in agents}, "__all__": truncated},
            infos,
        )

    def episode_metrics(self) -> dict[str, float]:
        if self.outcome is None:
            return {}
        return {f"{o}_rate": float(self.outcome == o) for o in ("success", "crash", "stuck")}

    @override(MultiAgentEnv)
    def render(self):
        return self.scene.render()

    @override(MultiAgentEnv)
    def close(self):
        self.scene.close()
