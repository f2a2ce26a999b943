"""The README's Python examples run as written."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(python_blocks()) >= 4


@pytest.mark.ray
@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_readme_example_runs(ray_session, index):
    exec(compile(python_blocks()[index], f"README.md[python block {index}]", "exec"), {})


def team_return(policy, episodes: int = 200) -> float:
    """Mean team return on the demo's task (cooperative navigation, 3 agents, 25 steps), seeded."""
    import numpy as np

    from rllib_damarl.integration.env_factory import make_env

    env = make_env("damarl/mpe_spread", {"N": 3, "max_cycles": 25})
    rng, returns = np.random.default_rng(0), []
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        total, done = 0.0, False
        while not done:
            obs, rewards, terminateds, truncateds, _ = env.step({a: policy(env.action_spaces[a], rng) for a in obs})
            total += sum(rewards.values())
            done = terminateds.get("__all__") or truncateds.get("__all__")
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def test_the_random_and_idle_policy_returns_the_readme_quotes():
    import numpy as np

    from rllib_damarl.demo import IDLE_POLICY_RETURN, RANDOM_POLICY_RETURN

    assert (
        f"random policy scores about\n{RANDOM_POLICY_RETURN}" in README.read_text()
        or f"random policy scores about {RANDOM_POLICY_RETURN}" in README.read_text().replace("\n", " ")
    )
    random = team_return(lambda space, rng: rng.uniform(space.low, space.high).astype(np.float32))
    idle = team_return(lambda space, rng: np.zeros(space.shape, np.float32))
    assert abs(random - RANDOM_POLICY_RETURN) < 1.5 and abs(idle - IDLE_POLICY_RETURN) < 1.5, (random, idle)


def test_the_readme_quotes_the_demo_summary_as_measured():
    """The demo's numbers in the README are those of its last measured run (docs/data/demo), which
    is rerun whenever the code changes them (its returns are deterministic: seeded, one process)."""
    import json

    summary = json.loads((README.parent / "docs" / "data" / "demo" / "summary.json").read_text())
    text = " ".join(README.read_text().split())
    found = re.search(
        r"summary: (\d+) env steps in (\d+) s \((\d+) steps/s\); greedy team return "
        r"(-?[\d.]+) -> (-?[\d.]+)",
        text,
    )
    assert found, "the README quotes no demo summary line"
    steps, wall, rate, first, final = found.groups()
    assert int(steps) == summary["env_steps"] == 150_000 and abs(int(wall) - summary["wall_s"]) <= 1
    assert abs(int(rate) - summary["env_steps"] / summary["wall_s"]) <= 1
    assert (first, final) == (f"{summary['first_eval_return']:.2f}", f"{summary['final_eval_return']:.2f}")
    assert (summary["action_delay"], summary["seed"], summary["variant"]) == (1, 0, "DAMA")  # the demo's defaults
