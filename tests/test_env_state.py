"""env_state: an env pickled mid-episode continues exactly as the original (same observations,
rewards, flags and resets), where plain pickle rebuilds mpe2's envs from their constructor args."""

from __future__ import annotations

import logging
import pickle

import numpy as np
import pytest

from rllib_damarl.delays.world import DelayedMultiAgentEnv
from rllib_damarl.envs.mpe import MPEEnv
from rllib_damarl.integration import env_state


def same_continuation(a, b, steps: int, seed: int) -> bool:
    """Whether a and b give bit-identical outputs for the same random actions over ``steps`` steps,
    resetting (unseeded) at episode ends."""
    rng = np.random.default_rng(seed)
    agents = a.possible_agents
    for _ in range(steps):
        actions = {}
        for aid in agents:
            space = a.get_action_space(aid)
            actions[aid] = (
                int(rng.integers(space.n))
                if hasattr(space, "n")
                else rng.uniform(space.low, space.high).astype(space.dtype)
            )
        out_a, out_b = a.step(actions), b.step(actions)
        obs_a, obs_b = out_a[0], out_b[0]
        if obs_a.keys() != obs_b.keys() or any(obs_a[k].tobytes() != obs_b[k].tobytes() for k in obs_a):
            return False
        if out_a[1:4] != out_b[1:4]:
            return False
        if out_a[2].get("__all__") or out_a[3].get("__all__"):
            ra, rb = a.reset()[0], b.reset()[0]
            if any(ra[k].tobytes() != rb[k].tobytes() for k in ra):
                return False
    return True


def advanced(env, steps: int = 7):
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(steps):
        env.step(
            {
                aid: rng.uniform(-1, 1, env.get_action_space(aid).shape)
                .astype(np.float32)
                .clip(env.get_action_space(aid).low, env.get_action_space(aid).high)
                for aid in env.possible_agents
            }
        )
    return env


@pytest.mark.parametrize("scenario", ["spread", "tag", "speaker_listener"])
@pytest.mark.parametrize("fast_step", [True, False])
def test_an_mpe_env_continues_mid_episode_exactly(scenario, fast_step):
    env = advanced(MPEEnv(scenario, fast_step=fast_step, max_cycles=10))
    copy = env_state.loads(env_state.dumps(env))
    assert same_continuation(env, copy, steps=45, seed=0)  # through four resets


def test_plain_pickle_would_rebuild_mpe2s_env_from_its_constructor_arguments():
    env = advanced(MPEEnv("spread", fast_step=False, max_cycles=10))
    rebuilt = pickle.loads(pickle.dumps(env))  # mpe2's raw_env comes back as a new, never-reset env
    with pytest.raises(AttributeError, match="terminations"):
        same_continuation(env, rebuilt, steps=1, seed=0)


def test_a_delayed_env_with_random_delays_continues_exactly():
    env = advanced(
        DelayedMultiAgentEnv(
            MPEEnv("spread", N=2, max_cycles=10),
            action_delay={"agent_0": {"uniform": [0, 3], "per": "step"}, "agent_1": 2},
        )
    )
    copy = env_state.loads(env_state.dumps(env))
    assert same_continuation(env, copy, steps=35, seed=5)


def test_the_intersection_continues_mid_episode_exactly():
    from rllib_damarl.envs.intersection import IntersectionEnv

    env = IntersectionEnv({"policy_frequency": 5})
    env.reset(seed=3)
    for _ in range(5):
        env.step({aid: env.get_action_space(aid).sample() for aid in env.agents})
    copy = env_state.loads(env_state.dumps(env))
    assert same_continuation(env, copy, steps=60, seed=2)


def test_what_cannot_be_pickled_raises_the_pickling_error():
    import threading

    env = MPEEnv("spread", max_cycles=10)
    env.lock = threading.Lock()
    with pytest.raises(TypeError, match="lock"):
        env_state.dumps(env)


def test_the_process_rng_state_sets_pythons_numpys_and_torchs_generators_back():
    import random

    import torch

    saved = env_state.process_rng_state()
    expected = (random.random(), np.random.random(), torch.rand(1).item())
    env_state.set_process_rng_state(saved)
    assert (random.random(), np.random.random(), torch.rand(1).item()) == expected


def test_saved_cuda_generators_without_as_many_cuda_devices_warn_and_set_the_others(caplog):
    import logging
    import random

    import torch

    saved = env_state.process_rng_state()
    expected = random.random()
    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    saved["torch_cuda"] = [torch.zeros(16, dtype=torch.uint8)] * (n + 1)  # one more device than here
    with caplog.at_level(logging.WARNING, logger=env_state.__name__):
        env_state.set_process_rng_state(saved)
    assert f"{n + 1} CUDA generator(s)" in caplog.text and "not restored" in caplog.text
    assert random.random() == expected


def test_saved_evaluation_states_without_evaluation_runners_warn(caplog):
    """A checkpoint with the evaluation runners' sampling states restored into an algorithm without
    evaluation runners says that they are dropped; the training runners' states still go to them."""
    from types import SimpleNamespace

    given = []
    runner = SimpleNamespace(env=object(), worker_index=0, set_sampling_state=given.append)
    group = SimpleNamespace(
        local_env_runner=runner, healthy_env_runner_ids=lambda: [], num_remote_env_runners=lambda: 0
    )
    algo = SimpleNamespace(env_runner_group=group, eval_env_runner_group=None)
    state = {env_state.COMPONENT_ENV_RUNNER_ENVS: {0: b"train"}, env_state.COMPONENT_EVAL_ENV_RUNNER_ENVS: {0: b"eval"}}
    with caplog.at_level(logging.WARNING, logger=env_state.__name__):
        env_state.set_sampling_states(algo, state, "X")
    assert given == [b"train"]
    assert any("without evaluation env runners" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger=env_state.__name__):
        env_state.set_sampling_states(algo, {env_state.COMPONENT_ENV_RUNNER_ENVS: {0: b"train"}}, "X")
    assert not caplog.records  # nothing dropped, every runner had its state


def test_an_unhealthy_remote_runner_at_restore_is_warned_of(caplog):
    """A remote runner that is not healthy when the state is restored gets none (it will start new
    episodes): the restore says so, though every healthy runner got its own."""
    from types import SimpleNamespace

    calls = []

    def foreach_env_runner(funcs, kwargs, local_env_runner, remote_worker_ids):
        calls.append((remote_worker_ids, kwargs))
        return [True] * len(remote_worker_ids)

    group = SimpleNamespace(
        local_env_runner=None,
        healthy_env_runner_ids=lambda: [1],
        num_remote_env_runners=lambda: 2,
        foreach_env_runner=foreach_env_runner,
    )
    algo = SimpleNamespace(env_runner_group=group, eval_env_runner_group=None)
    with caplog.at_level(logging.WARNING, logger=env_state.__name__):
        env_state.set_sampling_states(algo, {env_state.COMPONENT_ENV_RUNNER_ENVS: {1: b"one", 2: b"two"}}, "X")
    assert calls == [([1], [{"index": 1, "state": b"one"}])]
    assert any("unhealthy" in r.getMessage() for r in caplog.records)
