"""The reproduction campaigns: which trials reproduce which figure or table of the paper.

A trial is one training run of a tuned example (``tuned_examples/*.yaml``) at one point of its
grid, with an explicit seed: the YAML holds the settings (the paper preset, dt, budget, evaluation),
the trial only fixes the grid values and the seed, plus the campaign's overrides (e.g. the paper
table's gamma and network sizes for Fig. 4's sensitivity row). Its labels (task, variant, delay, ...) say which
cell of the report it belongs to.

    fig4          communication, navigation, predator-prey x DAMA / MA / DA / DDPG, k=1, 5 seeds;
                  predator-prey trains the predators against a fixed prey (as the paper's Fig. 4c):
                  the prey of one DDPG run (both sides trained, seed 0), frozen
                  + navigation at the paper table's gamma 0.99 and 2x128 nets, 3 seeds (sensitivity)
                  + predator-prey likewise (the predators at gamma 0.99 and 2x128; the same fixed prey)
                  + predator-prey DAMA and MA with critics over the predators only (critic_policies),
                  3 seeds: an ablation that tests why the centralized predators trail (not in the paper)
                  + predator-prey DAMA and MA whose actor loss takes the other agents' current actions
                  instead of the replayed ones (actor_loss_others: policy), 3 seeds: a second such test
    fig5          communication and navigation at dt 0.1 s and 0.2 s, DAMA vs MA,
                  k in {0, 1, 2, 4, 7, 10} (k=0 once: no delay, nothing to be aware of), 5 seeds (the paper's)
    table2        predator-prey at 0.2 / 0.4 / 0.6 s x the four variants, 5 seeds (the paper's), 30,000 episodes
    intersection  DAMA vs MA at 0.4 s and 0.8 s, 5 seeds: the paper's algorithm (single critics),
                  the TD3 extension, and MA with twin critics and no target smoothing (the control)
    delay-models  navigation trained under delay models (DAMA at k=2, per-episode random k in [0, 4]
                  without and with observe_delay, conservative, MA at k=2), 3 seeds, then every run
                  tested under the delays 0..6 and random delays in [0, 4] per episode and per step
                  (not in the paper)
    dama-ppo      DAMA-PPO (issue 34, not in the paper) on navigation dt 0.2 s: first a pilot, DAMA-PPO at
                  k=4 for 2M env steps (seed 0), whose greedy learning curve chose the budget (the tuned
                  example's stop), then DAMA-PPO, MA-PPO and DA-PPO at k=1 and k=4, 5 seeds; the report
                  compares them with DAMA-DDPG's Fig. 5 runs of the same cells
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rllib_damarl.algorithms.dama_ddpg.variants import VARIANTS
from rllib_damarl.algorithms.dama_ppo.variants import VARIANTS as PPO_VARIANTS

# The ablations as (centralized_critic, aware): the paper's four algorithms.

# Greedy evaluation of every finished trial: episodes and the seed of the first (fixed for all).
FINAL_EVAL_EPISODES = 100
FINAL_EVAL_SEED = 10_000


@dataclasses.dataclass(frozen=True)
class Trial:
    """One training run: ``file``'s ``experiment`` with ``overrides`` (dotted config keys) set."""

    campaign: str
    name: str  # unique in its campaign; the result file's name
    file: str  # a tuned example, relative to the repository root
    experiment: str
    labels: dict[str, Any]  # the report's cell: task, variant, delay, ...
    overrides: dict[str, Any]  # config keys (dotted for nesting) set on the experiment, seed included
    stop: dict[str, Any] = dataclasses.field(default_factory=dict)  # extra stop conditions
    needs: list[str] = dataclasses.field(default_factory=list)  # trials that must finish first
    keep_modules: list[str] = dataclasses.field(default_factory=list)  # policies whose trained module is committed

    @property
    def seed(self) -> int:
        return int(self.overrides["seed"])

    def spec(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_spec(cls, spec: dict) -> Trial:
        return cls(**spec)

    def __hash__(self) -> int:
        return hash((self.campaign, self.name))


def _variant(name: str) -> dict:
    centralized, aware = VARIANTS[name]
    return {"centralized_critic": centralized, "aware": aware}


PREY_SOURCE = "predator-prey-prey-source-s0"
PREDATOR_CRITIC_TASK = "predator-prey, critic over the predators"
PREDATOR_TABLE_TASK = "predator-prey (gamma 0.99, 2x128)"
CURRENT_ACTIONS_TASK = "predator-prey, actor loss with the others' current actions"


def kept_module(campaign: str, trial: str, policy: str) -> str:
    """Where a trial's kept policy module is committed (relative to the repository root)."""
    return f"docs/data/reproduction/{campaign}/modules/{trial}/{policy}"


def _predators(
    file: str,
    name: str,
    task: str,
    variant: str,
    seed: int,
    extra: dict | None = None,
    predator_overrides: dict | None = None,
) -> Trial:
    """A fig4 predator-prey trial: the predators of ``variant`` trained against the frozen DDPG prey of
    :data:`PREY_SOURCE` (``extra``: more config keys; ``predator_overrides``: the predators' own)."""
    centralized, aware = VARIANTS[variant]
    prey = {"prey": {"centralized_critic": False}}
    return Trial(
        "fig4",
        name,
        file,
        "predator-prey",
        {"task": task, "variant": variant, "k": 1},
        {
            "centralized_critic": centralized,
            **(extra or {}),
            "aware": {"predator": aware, "prey": False},
            "policy_overrides": {"predator": predator_overrides, **prey} if predator_overrides else prey,
            "policies_to_train": ["predator"],
            "load_policies": {"prey": kept_module("fig4", PREY_SOURCE, "prey")},
            "seed": seed,
        },
        needs=[PREY_SOURCE],
    )


def fig4() -> list[Trial]:
    file = "tuned_examples/fig4_cooperative_tasks.yaml"
    tasks = {"communication": "cooperative-communication", "navigation": "cooperative-navigation"}
    # The fixed prey of Fig. 4c: the prey of a DDPG run (predators and prey trained together).
    out = [
        Trial(
            "fig4",
            PREY_SOURCE,
            file,
            "predator-prey",
            {"task": "predator-prey (prey source)", "variant": "DDPG"},
            {**_variant("DDPG"), "seed": 0},
            keep_modules=["prey"],
        )
    ]
    for seed in range(5):  # seed-major: a partial campaign has every cell at some seeds
        for task, experiment in tasks.items():
            for variant in VARIANTS:
                out.append(
                    Trial(
                        "fig4",
                        f"{task}-{variant}-s{seed}",
                        file,
                        experiment,
                        {"task": task, "variant": variant, "k": 1},
                        {**_variant(variant), "seed": seed},
                    )
                )
        for variant in VARIANTS:  # predators of each variant against the frozen DDPG prey
            out.append(_predators(file, f"predator-prey-{variant}-s{seed}", "predator-prey", variant, seed))
    table = {"gamma": 0.99, "actor_hiddens": [128, 128], "critic_hiddens": [128, 128]}
    for seed in range(3):  # the paper's table (gamma 0.99, 2x128) where it differs from its code
        for variant in VARIANTS:
            out.append(
                Trial(
                    "fig4",
                    f"navigation-table-preset-{variant}-s{seed}",
                    file,
                    "cooperative-navigation",
                    {"task": "navigation (gamma 0.99, 2x128)", "variant": variant, "k": 1},
                    {**_variant(variant), "seed": seed, **table},
                )
            )
    for seed in range(3):  # predator-prey at the table's settings: the predators' (the prey is the same module)
        for variant in VARIANTS:
            out.append(
                _predators(
                    file,
                    f"predator-prey-table-preset-{variant}-s{seed}",
                    PREDATOR_TABLE_TASK,
                    variant,
                    seed,
                    predator_overrides=table,
                )
            )
    # Why the centralized predators trail: their critics without the fixed prey; their actor loss with
    # the other agents' current actions instead of the replayed ones.
    ablations = {
        PREDATOR_CRITIC_TASK: ("predator-critic", {"critic_policies": ["predator"]}),
        CURRENT_ACTIONS_TASK: ("current-actions", {"actor_loss_others": "policy"}),
    }
    for task, (short, extra) in ablations.items():
        for seed in range(3):
            for variant in ("DAMA", "MA"):
                out.append(_predators(file, f"predator-prey-{variant}-{short}-s{seed}", task, variant, seed, extra))
    return out


def fig5() -> list[Trial]:
    file = "tuned_examples/fig5_delay_sensitivity.yaml"
    tasks = {"communication": "communication-delay-sweep", "navigation": "navigation-delay-sweep"}
    out = []
    for seed in range(5):  # seed-major: a partial campaign has every cell at some seeds
        for dt in (0.1, 0.2):
            for task, experiment in tasks.items():
                for k in (0, 1, 2, 4, 7, 10):
                    for variant in ("DAMA",) if k == 0 else ("DAMA", "MA"):
                        out.append(
                            Trial(
                                "fig5",
                                f"{task}-dt{dt}-{variant if k else 'k0'}-k{k}-s{seed}",
                                file,
                                experiment,
                                {"task": task, "dt": dt, "variant": variant, "k": k},
                                {"env_config.dt": dt, "action_delay": k, "aware": VARIANTS[variant][1], "seed": seed},
                            )
                        )
    return out


def table2() -> list[Trial]:
    file = "tuned_examples/table2_predator_prey.yaml"
    out = []
    for seed in range(5):  # seed-major
        for delay_s in (0.2, 0.4, 0.6):
            for variant in VARIANTS:
                out.append(
                    Trial(
                        "table2",
                        f"predator-prey-{delay_s}s-{variant}-s{seed}",
                        file,
                        "table2-predator-prey",
                        {"task": "predator-prey", "delay_s": delay_s, "variant": variant},
                        {**_variant(variant), "action_delay_s": delay_s, "seed": seed},
                        keep_modules=["predator", "prey"],
                    )
                )  # for the cross-play, on any machine
    return out


def intersection() -> list[Trial]:
    file = "tuned_examples/intersection.yaml"
    algorithms = {  # label -> (variants, overrides of the tuned example, which uses TD3's additions)
        "paper (single critics)": (("DAMA", "MA"), {"twin_q": False, "target_action_noise": 0.0}),
        "TD3 extension": (("DAMA", "MA"), {}),
        "control: twin critics, no smoothing": (("MA",), {"twin_q": True, "target_action_noise": 0.0}),
    }
    short = {
        "paper (single critics)": "paper",
        "TD3 extension": "td3",
        "control: twin critics, no smoothing": "control",
    }
    out = []
    for seed in range(5):
        for delay_s in (0.4, 0.8):
            for algorithm, (variants, extra) in algorithms.items():
                for variant in variants:
                    out.append(
                        Trial(
                            "intersection",
                            f"{short[algorithm]}-{delay_s}s-{variant}-s{seed}",
                            file,
                            "intersection-delays",
                            {"algorithm": algorithm, "delay_s": delay_s, "variant": variant},
                            {**extra, "action_delay_s": delay_s, "aware": VARIANTS[variant][1], "seed": seed},
                        )
                    )
    return out


# The training delays of the delay-models campaign: label -> (trial name, config overrides).
TRAINING_DELAYS = {
    "DAMA k=2": ("DAMA-k2", {"action_delay": 2, "aware": True}),
    "DAMA random k in [0, 4]": ("DAMA-random", {"action_delay": {"uniform": [0, 4]}, "aware": True}),
    "DAMA random k in [0, 4], observe_delay": (
        "DAMA-random-observed",
        {"action_delay": {"uniform": [0, 4]}, "aware": True, "observe_delay": True},
    ),
    "DAMA conservative [0, 4]": (
        "DAMA-conservative",
        {"action_delay": {"uniform": [0, 4], "per": "step", "conservative": True}, "aware": True},
    ),
    "MA k=2": ("MA-k2", {"action_delay": 2, "aware": False}),
}
# The test delays of the delay-models campaign (``damarl robustness`` syntax): constant 0..6, the
# randomized runs' training distribution (per episode), and per-step jitter in the same range.
TEST_DELAYS = ["0..6", "episode:0-4", "random:0-4"]


def delay_models() -> list[Trial]:
    file = "tuned_examples/delay_models.yaml"
    out = []  # by seed, observe_delay's runs last (the other four are the regimes to compare first)
    for label, (short, overrides) in TRAINING_DELAYS.items():
        for seed in range(3):
            out.append(
                Trial(
                    "delay-models",
                    f"navigation-{short}-s{seed}",
                    file,
                    "navigation-delay-models",
                    {"task": "navigation", "training delay": label},
                    {**overrides, "seed": seed},
                    keep_modules=["agent_0", "agent_1", "agent_2"],
                )
            )
    return sorted(out, key=lambda t: ("observe_delay" in t.labels["training delay"], t.seed))


PPO_PILOT = "navigation-dt0.2-DAMA-PPO-k4-pilot-s0"
PPO_PILOT_STEPS = 2_000_000  # the upper bound on the budget
PPO_KS = (4, 1)  # k=4 first: its claims weigh most


def dama_ppo() -> list[Trial]:
    file = "tuned_examples/dama_ppo_navigation.yaml"  # its stop is the campaign's budget (the pilot chose it)
    experiment = "navigation-dama-ppo"

    def trial(name: str, run: str, variant: str, k: int, seed: int, stop: dict | None = None) -> Trial:
        centralized, aware = PPO_VARIANTS[variant]
        return Trial(
            "dama-ppo",
            name,
            file,
            experiment,
            {"run": run, "task": "navigation", "dt": 0.2, "variant": variant, "k": k},
            {"centralized_critic": centralized, "aware": aware, "action_delay": k, "seed": seed},
            stop=stop or {},
        )

    out = [trial(PPO_PILOT, "pilot", "DAMA-PPO", 4, 0, {"num_env_steps_sampled_lifetime": PPO_PILOT_STEPS})]
    for seed in range(5):  # seed-major
        for k in PPO_KS:
            for variant in ("DAMA-PPO", "MA-PPO", "DA-PPO"):
                out.append(trial(f"navigation-dt0.2-{variant}-k{k}-s{seed}", "campaign", variant, k, seed))
    return out


CAMPAIGNS = {
    "fig4": fig4,
    "fig5": fig5,
    "table2": table2,
    "intersection": intersection,
    "delay-models": delay_models,
    "dama-ppo": dama_ppo,
}


def trials(campaign: str) -> list[Trial]:
    """The campaign's trials, in the order they run (claims with the most weight first)."""
    if campaign not in CAMPAIGNS:
        raise ValueError(f"unknown campaign {campaign!r}; choose from {sorted(CAMPAIGNS)}")
    out = CAMPAIGNS[campaign]()
    names = [t.name for t in out]
    assert len(set(names)) == len(names), f"duplicate trial names in {campaign}"
    return out
