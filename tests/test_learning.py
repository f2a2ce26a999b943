"""It learns: on a delayed task where pending actions matter, DAMA clearly beats MA (CI-sized).

damarl/stop_on_target with a 3-step action delay: the delay-aware agents can cancel what is still
in flight and stop on their targets after the 3 uncontrollable steps (best possible return about
-3 for two agents over 16 steps; doing nothing scores about -16); delay-unaware agents cannot.
"""

from __future__ import annotations

import pytest

from rllib_damarl import with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

pytestmark = pytest.mark.ray

STEPS = 16_000


def stop_on_target(aware: bool, seed: int) -> DAMADDPGConfig:
    config = (
        DAMADDPGConfig()
        .environment("damarl/stop_on_target", env_config={"num_agents": 2, "max_steps": 16})
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=4, rollout_fragment_length=16)
        .training(
            actor_lr=1e-3,
            critic_lr=1e-3,
            gamma=0.9,
            train_batch_size_per_learner=256,
            env_steps_per_update=4,
            num_steps_sampled_before_learning_starts=1000,
            exploration_initial_scale=0.3,
            exploration_final_scale=0.05,
            exploration_anneal_timesteps=STEPS,
        )
        .evaluation(
            evaluation_duration=100,
            evaluation_duration_unit="episodes",
            evaluation_num_env_runners=0,
            evaluation_config=DAMADDPGConfig.overrides(explore=False, num_envs_per_env_runner=1),
        )
        .reporting(min_sample_timesteps_per_iteration=2000)
        .debugging(seed=seed)
    )
    return with_delays(config, action_delay=3, aware=aware)


def greedy_return(aware: bool, seed: int) -> float:
    algo = stop_on_target(aware, seed).build_algo()
    try:
        while algo.train()["env_runners"]["num_env_steps_sampled_lifetime"] < STEPS:
            pass
        return algo.evaluate()["env_runners"]["episode_return_mean"]
    finally:
        algo.stop()


def test_dama_beats_ma_when_pending_actions_matter(ray_session):
    dama, ma = greedy_return(True, seed=0), greedy_return(False, seed=0)
    assert dama > -7.0, f"DAMA did not learn to stop on target: {dama:.2f}"
    assert dama > ma + 4.0, f"DAMA {dama:.2f} vs MA {ma:.2f}"
