"""DAMA-DDPG's lean sampling path (JointEnvRunner) against the standard one (MultiAgentEnvRunner +
PendingActions): the same joint transitions and metrics for a seed, training runs that stay
identical, the fused joint update against RLlib's Learner.update, remote runners on a second node,
sub-env fault tolerance, and the errors for what the lean path does not run."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.connectors.connector_v2 import ConnectorV2
from ray.rllib.core.columns import Columns
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.policy.sample_batch import MultiAgentBatch, SampleBatch

from rllib_damarl import EpisodeMetrics, RandomDelay, with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig, JointEnvRunner, JointReplayBuffer
from tests.probe_env import ProbeEnv
from tests.test_dama_ddpg import PROBE_KINDS, probe_config, tag_mixed_config

pytestmark = pytest.mark.ray

RUNNERS = (JointEnvRunner, MultiAgentEnvRunner)
EPISODE_METRICS = (
    "episode_return_mean",
    "episode_len_mean",
    "episode_return_min",
    "episode_return_max",
    "num_episodes",
    "num_env_steps_sampled",
    "agent_episode_returns_mean",
    "module_episode_returns_mean",
    "num_agent_steps_sampled",
    "num_module_steps_sampled",
)


OBSERVATION_DELAYS = {"pa": 0, "pb": 2, "pc": 1}


def probe_game(
    ends: dict | None = None, observed: bool = False, observation_delay: dict | None = None
) -> DAMADDPGConfig:
    """Three agents (Box, Discrete, Box) on three policies, per-agent delays 2 / 1 / 0, 7-step
    episodes (truncated, or terminated at ``ends``), 3 envs, fragments that cut episodes.
    ``observed``: a per-step random delay in [0, 2] for the first agent and a per-episode one in
    [0, 3] for the second, both with ``observe_delay``."""
    env_config = {"kinds": PROBE_KINDS, "horizon": 7, **({"ends": ends} if ends else {})}
    cfg = (
        probe_config(exploration_initial_scale=0.5)
        .environment(ProbeEnv, env_config=env_config)
        .env_runners(num_envs_per_env_runner=3, rollout_fragment_length=5)
        .debugging(seed=3)
    )
    if observed:
        return with_delays(
            cfg,
            action_delay={"pa": RandomDelay(0, 2, per="step"), "pb": RandomDelay(0, 3), "pc": 0},
            observe_delay={"pa": True, "pb": True},
        )
    return with_delays(cfg, action_delay={"pa": 2, "pb": 1, "pc": 0}, observation_delay=observation_delay)


def assert_rows_are_one_wall_step(buffer: JointReplayBuffer, observation_delay: dict, horizon: int = 7) -> None:
    """The reference for different observation delays: row b holds, for every agent, the world's
    output of one wall step s. A probe observation starts with the env step it shows, so agent a's
    x shows clip(s - d_a, 0, horizon) and x' clip(s + 1 - d_a, 0, horizon) (start and end padding),
    and its reward is that of env step s + 1 - d_a (10 x the step + the executed action's code), or 0
    while padding."""
    d = {pid: observation_delay[pid] for pid in buffer.data}
    for row in range(len(buffer)):
        cols = {
            pid: {c: buffer.data[pid][c][row, 0] for c in (Columns.OBS, Columns.NEXT_OBS, Columns.REWARDS)}
            for pid in buffer.data
        }

        def fits(s: int) -> bool:
            for pid, c in cols.items():  # noqa: B023 (cols of this iteration)
                step = s + 1 - d[pid]
                if c[Columns.OBS][0] != np.clip(s - d[pid], 0, horizon) or c[Columns.NEXT_OBS][0] != np.clip(
                    step, 0, horizon
                ):
                    return False
                if not (
                    abs(c[Columns.REWARDS] - 10 * step) <= 3.5 if 1 <= step <= horizon else c[Columns.REWARDS] == 0
                ):
                    return False
            return True

        assert any(fits(s) for s in range(horizon + max(d.values()))), {
            pid: c[Columns.OBS][:1] for pid, c in cols.items()
        }


def tag_game(exploration: float = 0.2) -> DAMADDPGConfig:
    """Predator-prey: three predators share one delayed, delay-aware policy; touches are logged."""
    return (
        tag_mixed_config()
        .env_runners(num_envs_per_env_runner=4, rollout_fragment_length=10)
        .training(exploration_initial_scale=exploration)
        .callbacks(EpisodeMetrics)
    )


def sampled(config: DAMADDPGConfig, runner_cls, calls: int = 4):
    """A runner of ``runner_cls``: one warm-up call with random actions, then ``calls`` exploring
    calls; returns (joint buffer holding everything, reduced metrics, greedy-evaluation metrics)."""
    runner = runner_cls(config=config.copy(copy_frozen=False).env_runners(env_runner_cls=runner_cls))
    try:
        buffer = JointReplayBuffer(10_000, config.agents_of_policy())
        buffer.add(runner.sample(random_actions=True))
        for _ in range(calls):
            buffer.add(runner.sample())
        metrics = runner.get_metrics()
        episodes = runner.sample(num_episodes=5, explore=False)
        return buffer, metrics, runner.get_metrics(), sum(e.env_steps() for e in episodes)
    finally:
        runner.stop()


def assert_same_rows(a: JointReplayBuffer, b: JointReplayBuffer) -> None:
    assert len(a) == len(b) > 0
    assert a.data.keys() == b.data.keys()
    for pid in a.data:
        for col in a.data[pid]:
            x, y = a.data[pid][col][: len(a)], b.data[pid][col][: len(b)]
            assert x.dtype == y.dtype and x.shape == y.shape, (pid, col)
            np.testing.assert_array_equal(x, y, err_msg=f"{pid} {col}")


def reduced(metrics: dict, key: str):
    value = metrics[key]
    return {k: v.peek() for k, v in value.items()} if isinstance(value, dict) else value.peek()


@pytest.mark.parametrize(
    "game", ["truncated", "terminated", "shared_policy", "observed_random_delays", "observation_delays"]
)
def test_lean_and_standard_paths_sample_the_same_joint_transitions_and_metrics(ray_session, game):
    """Per-agent delays, a Discrete agent, episodes cut by fragments, truncation or termination,
    random warm-up, then exploration. With a shared policy the standard path orders the agents of
    one forward batch by a set's (per-process hash) order, so which agent gets which exploration
    noise draw differs between processes there; that game explores without noise here."""
    config = {
        "truncated": lambda: probe_game(),
        "terminated": lambda: probe_game(ends={"a": 5, "b": 5, "c": 5}),
        "shared_policy": lambda: tag_game(exploration=0.0),
        "observed_random_delays": lambda: probe_game(observed=True),
        "observation_delays": lambda: probe_game(observation_delay=OBSERVATION_DELAYS),
    }[game]()
    (lean, m_lean, e_lean, n_lean), (std, m_std, e_std, n_std) = (sampled(config, cls) for cls in RUNNERS)
    assert_same_rows(lean, std)
    done = std.data[next(iter(std.data))][Columns.TERMINATEDS][: len(std)]
    assert done.any() == (game == "terminated")
    if game == "shared_policy":
        assert std.data["predator"][Columns.OBS].shape[1:] == (3, 16 + 2 * 5)
        assert "touches_per_episode" in m_std
    if game == "observation_delays":  # different per agent: the episodes still end together
        assert_rows_are_one_wall_step(std, OBSERVATION_DELAYS)
        assert reduced(m_std, "episode_len_mean") == 7 + max(OBSERVATION_DELAYS.values())
    if game == "observed_random_delays":  # the pending actions of the maximum delay, and their delays
        width = {pid: std.data[pid][Columns.OBS].shape[-1] for pid in std.data}
        assert width == {"pa": 3 + 2 * (2 + 1), "pb": 4 + 3 * (3 + 1), "pc": 2}  # obs + k x (action, delay)
    keys = EPISODE_METRICS + (("touches_per_episode",) if game == "shared_policy" else ())
    for key in keys:
        assert reduced(m_lean, key) == pytest.approx(reduced(m_std, key), rel=1e-9), key
    # Greedy evaluation by episodes (evaluate()'s call): the same episodes and steps.
    assert n_lean == n_std
    for key in ("episode_return_mean", "num_episodes", "episode_len_mean"):
        assert reduced(e_lean, key) == pytest.approx(reduced(e_std, key), rel=1e-9), key


def test_a_seed_trains_identically_on_both_paths(ray_session):
    """Same seed, same config: after warm-up, updates and weight syncs, both paths hold the same
    replay buffer and the same learner weights."""
    runs = []
    for cls in RUNNERS:
        algo = probe_game().env_runners(env_runner_cls=cls).build_algo()
        try:
            for _ in range(4):
                result = algo.train()
            assert result["num_joint_updates_lifetime"] > 0
            weights = {
                pid: {k: v.clone() for k, v in algo.learner_group._learner.module[pid].unwrapped().state_dict().items()}
                for pid in ("pa", "pb", "pc")
            }
            runs.append((algo.replay_buffer, weights, result["env_runners"]["episode_return_mean"]))
        finally:
            algo.stop()
    (buf_a, w_a, ret_a), (buf_b, w_b, ret_b) = runs
    assert_same_rows(buf_a, buf_b)
    for pid in w_a:
        for k in w_a[pid]:
            torch.testing.assert_close(w_a[pid][k], w_b[pid][k], rtol=0, atol=0)
    assert ret_a == ret_b


def test_joint_update_matches_rllibs_learner_update(ray_session):
    """The fused path (fast global-norm clipping, one finiteness check, no per-call plumbing)
    takes the same optimizer steps as RLlib's Learner.update, with clipping active."""
    algo = probe_config(grad_clip=0.05).build_algo()
    try:
        algo.train()
        algo.train()
        learner = algo.learner_group._learner
        state = learner.get_state()
        batch = algo.replay_buffer.sample_columns(32)
        torch.manual_seed(0)  # the Discrete policy's Gumbel-softmax draws from torch's global RNG
        learner.update(
            batch=MultiAgentBatch({pid: SampleBatch(cols) for pid, cols in batch.items()}, env_steps=32),
            timesteps={"num_env_steps_sampled_lifetime": 100},
        )
        by_rllib = {
            pid: {k: v.clone() for k, v in learner.module[pid].unwrapped().state_dict().items()}
            for pid in ("pa", "pb", "pc")
        }
        learner.set_state(state)
        torch.manual_seed(0)
        results = learner.joint_update([batch], timesteps={"num_env_steps_sampled_lifetime": 100})
        for pid, weights in by_rllib.items():
            for k, v in learner.module[pid].unwrapped().state_dict().items():
                torch.testing.assert_close(v, weights[k], rtol=1e-5, atol=1e-7)
        norm = results["pa"]["gradients_critic_global_norm"].peek()
        assert norm > 0.05  # the clip was active
        assert {"critic_loss", "actor_loss", "q_mean"} <= set(results["pa"])
    finally:
        algo.stop()


class FlakyProbeEnv(ProbeEnv):
    """A ProbeEnv whose ``fail_at``-th step (counted over the process) raises once."""

    steps = 0

    def step(self, action_dict):
        FlakyProbeEnv.steps += 1
        if FlakyProbeEnv.steps == self.fail_at:
            raise RuntimeError("simulated env crash")
        return super().step(action_dict)

    def __init__(self, config=None):
        config = dict(config or {})
        self.fail_at = config.pop("fail_at")
        super().__init__(config)


@pytest.mark.parametrize("restart", [True, False])
def test_sub_env_failures_on_the_lean_path(ray_session, restart):
    """With restart_failed_sub_environments the envs are recreated and sampling goes on (the
    unfinished episodes are dropped, as RLlib does); without it the error reaches the caller."""
    FlakyProbeEnv.steps = 0
    cfg = (
        probe_config()
        .environment(FlakyProbeEnv, env_config={"kinds": PROBE_KINDS, "horizon": 7, "fail_at": 20})
        .env_runners(num_envs_per_env_runner=2, rollout_fragment_length=10)
        .fault_tolerance(restart_failed_sub_environments=restart)
    )
    runner = JointEnvRunner(config=with_delays(cfg, action_delay=1))
    try:
        if not restart:
            with pytest.raises(RuntimeError):
                runner.sample(random_actions=True)
            return
        samples = runner.sample(random_actions=True) + runner.sample(random_actions=True)
        buffer = JointReplayBuffer(1000, {"pa": ["a"], "pb": ["b"], "pc": ["c"]})
        buffer.add(samples)
        obs = buffer.data["pa"][Columns.OBS][: len(buffer), 0, 0]
        nxt = buffer.data["pa"][Columns.NEXT_OBS][: len(buffer), 0, 0]
        np.testing.assert_array_equal(nxt, obs + 1)  # every kept row is a real transition
        assert runner.get_metrics()["num_env_step_failures"].peek() == 1
    finally:
        runner.stop()


class FailOnceProbeEnv(ProbeEnv):
    """A ProbeEnv that raises at its ``fail_at``-th step, once over all processes (a marker file)."""

    def __init__(self, config=None):
        config = dict(config or {})
        self.fail_at, self.marker, self.steps = config.pop("fail_at"), config.pop("marker"), 0
        super().__init__(config)

    def step(self, action_dict):
        import os

        self.steps += 1
        if self.steps == self.fail_at and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            raise RuntimeError("the simulator lost its connection (sensor 7)")
        return super().step(action_dict)


def failing_game(tmp_path, runner_cls, remote: int, restart: bool, sample_during_update=False) -> DAMADDPGConfig:
    cfg = (
        probe_config()
        .environment(
            FailOnceProbeEnv,
            env_config={"kinds": PROBE_KINDS, "horizon": 7, "fail_at": 30, "marker": str(tmp_path / "failed")},
        )
        .env_runners(
            num_env_runners=remote, num_envs_per_env_runner=2, rollout_fragment_length=10, env_runner_cls=runner_cls
        )
        .fault_tolerance(restart_failed_env_runners=restart, delay_between_env_runner_restarts_s=0.0)
        .training(sample_during_update=sample_during_update)
    )
    return with_delays(cfg, action_delay=1)


@pytest.mark.parametrize("path", ["lean local", "standard local", "lean remote sample_during_update"])
def test_a_crashing_env_s_own_message_reaches_the_user(ray_session, tmp_path, path):
    runner_cls = MultiAgentEnvRunner if path.startswith("standard") else JointEnvRunner
    remote, overlapped = int("remote" in path), path.endswith("sample_during_update")
    game = failing_game(tmp_path, runner_cls, remote=remote, restart=False, sample_during_update=overlapped)
    algo = game.build_algo()
    try:
        with pytest.raises(
            Exception, match=r"the env failed: RuntimeError: the simulator lost its connection \(sensor 7\)"
        ):
            for _ in range(5):
                algo.train()
    finally:
        algo.stop()


def test_with_restart_failed_env_runners_the_lean_path_survives_a_crash(ray_session, tmp_path):
    """The remote runner's process ends with the env's error and is restarted; training goes on, and
    the rows of the interrupted sample are dropped with it: every row is a real transition. Sampling
    during updates (the default with a remote runner), the restarted runner samples with the last
    weights sent (lag 1 again)."""
    game = failing_game(tmp_path, JointEnvRunner, remote=1, restart=True, sample_during_update=True)
    algo = game.build_algo()
    try:
        for _ in range(6):
            result = algo.train()
        assert (tmp_path / "failed").exists()  # it did crash
        assert algo.env_runner_group.num_healthy_remote_workers() == 1
        assert result["weights_lag"] == 1
        buffer = algo.replay_buffer
        assert len(buffer) >= 60
        obs, nxt = (buffer.data["pa"][c][: len(buffer), 0, 0] for c in (Columns.OBS, Columns.NEXT_OBS))
        np.testing.assert_array_equal(nxt, obs + 1)  # no half-episode rows
    finally:
        algo.stop()


class PassThrough(ConnectorV2):
    """A user's env-to-module piece (it changes nothing; the lean path cannot know that)."""

    def __call__(self, *, batch, **kwargs):
        return batch


def test_the_lean_path_refuses_connector_pieces_it_does_not_run(ray_session):
    cfg = probe_config().env_runners(env_to_module_connector=lambda env, spaces, device: PassThrough())
    with pytest.raises(ValueError, match="env_runner_cls=.*MultiAgentEnvRunner"):
        JointEnvRunner(config=cfg)
    # The standard path runs them.
    runner = MultiAgentEnvRunner(config=cfg.copy(copy_frozen=False).env_runners(env_runner_cls=MultiAgentEnvRunner))
    runner.sample(random_actions=True)
    runner.stop()


def test_the_lean_path_needs_every_agent_at_every_step(ray_session):
    cfg = probe_config().environment(ProbeEnv, env_config={"kinds": PROBE_KINDS, "horizon": 7, "ends": {"a": 3}})
    runner = JointEnvRunner(config=cfg)
    try:
        with pytest.raises(ValueError, match=r"agents \['a'\] ended before the episode did"):
            runner.sample(random_actions=True)
    finally:
        runner.stop()


def test_the_lean_path_samples_with_its_modules_in_eval_mode(ray_session):
    """Switched once when the runner builds them, and still after it receives new weights."""
    runner = JointEnvRunner(config=probe_game())
    try:
        modules = dict(runner.module.items())
        assert modules and not any(m.training for m in modules.values())
        runner.set_state(runner.get_state())
        runner.sample()
        assert not any(m.training for m in runner.module._rl_modules.values())
    finally:
        runner.stop()


@pytest.fixture
def two_node_cluster(ray_session):
    """A simulated two-node Ray cluster (one CPU each; the second node offers resource
    "second_node"), in place of the session's local Ray, which is restored afterwards."""
    import ray
    from ray.cluster_utils import Cluster

    from rllib_damarl.integration.local_ray import start_local_ray

    ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1, resources={"second_node": 1})
    ray.init(address=cluster.address, log_to_driver=False, configure_logging=False)
    try:
        yield cluster
    finally:
        ray.shutdown()
        cluster.shutdown()
        start_local_ray(2, log_to_driver=False)


def test_lean_path_with_remote_env_runners_on_a_second_node(two_node_cluster):
    """Two remote env runners, one per node (one CPU each), sampling while the learner updates
    (sample_during_update), each stepping its sub-envs batched."""
    import ray

    cfg = tag_game().env_runners(num_env_runners=2, num_cpus_per_env_runner=1).training(sample_during_update=True)
    algo = cfg.build_algo()
    try:
        nodes = algo.env_runner_group.foreach_env_runner(
            lambda r: (type(r).__name__, ray.get_runtime_context().get_node_id(), r.batched_unsupported),
            local_env_runner=False,
        )
        assert len(nodes) == 2 and all(cls == "JointEnvRunner" for cls, _, _ in nodes)
        assert len({n for _, n, _ in nodes}) == 2  # one runner on each node
        for _ in range(3):
            result = algo.train()
        assert result["weights_lag"] == 1
        assert algo.env_runner_group.foreach_env_runner(lambda r: r.batched_unsupported, local_env_runner=False) == [
            None,
            None,
        ]
        assert result["num_joint_updates_lifetime"] > 0
        assert np.isfinite(result["learners"]["predator"]["critic_loss"])
        assert "touches_per_episode" in result["env_runners"]
    finally:
        algo.stop()
