"""Fig. 4 (the effect of delay awareness, k=1): the paper's claims per task, why the centralized
predators trail on predator-prey (their learning speed, our two ablations, the gradient-noise
experiment), and the learning curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.records import ROOT
from reproduction.report import gradient_noise
from reproduction.report.aggregate_view import View
from reproduction.report.cells import Cells, curve_mean
from reproduction.report.comparisons import OURS
from reproduction.report.paper import FIG4_CENTRAL, FIG4_QUOTE
from reproduction.report.plots import save
from reproduction.report.section import Measured, Section
from reproduction.report.verdicts import Claim, claims_table
from reproduction.trials import (
    CURRENT_ACTIONS_TASK,
    FINAL_EVAL_EPISODES,
    PREDATOR_CRITIC_TASK,
    PREDATOR_TABLE_TASK,
    VARIANTS,
)
from rllib_damarl.analysis.plotting import pyplot


def claims() -> list[Claim]:
    out = []
    for task in ("communication", "navigation", "navigation (gamma 0.99, 2x128)"):
        for other in ("MA", "DA", "DDPG"):
            out.append(
                Claim(
                    FIG4_QUOTE, task, "team_return", {"task": task, "variant": "DAMA"}, {"task": task, "variant": other}
                )
            )
        for other in ("MA", "DA"):
            out.append(
                Claim(
                    FIG4_QUOTE, task, "team_return", {"task": task, "variant": other}, {"task": task, "variant": "DDPG"}
                )
            )
    for task in ("predator-prey", PREDATOR_TABLE_TASK):  # Fig. 4c: predators against the fixed prey
        where = task.replace("predator-prey", "predator-prey (fixed DDPG prey)", 1)
        for metric_name in ("predator_return", "touches_per_episode"):
            for other in ("MA", "DA", "DDPG"):
                out.append(
                    Claim(
                        FIG4_QUOTE,
                        where,
                        metric_name,
                        {"task": task, "variant": "DAMA"},
                        {"task": task, "variant": other},
                    )
                )
            for other in ("MA", "DA"):
                out.append(
                    Claim(
                        FIG4_QUOTE,
                        where,
                        metric_name,
                        {"task": task, "variant": other},
                        {"task": task, "variant": "DDPG"},
                    )
                )
    out.append(
        Claim(
            FIG4_CENTRAL,
            "communication",
            "team_return",
            {"task": "communication", "variant": "MA"},
            {"task": "communication", "variant": "DA"},
        )
    )
    return out


# Our tests of why the centralized predators trail: task label -> (section title, what the runs change,
# the hypothesis that the change helps, the condition in words).
ABLATIONS = {
    PREDATOR_CRITIC_TASK: (
        "critics without the prey",
        "Their critics see the fixed prey's observation and action besides the three predators'; these runs "
        "train the same DAMA and MA predators with critics over the predators only (`critic_policies: "
        "[predator]`), against the same frozen prey, at the same settings.",
        "leaving the fixed prey out of the critic helps",
        "without the prey in the critic",
    ),
    CURRENT_ACTIONS_TASK: (
        "the other agents' current actions in the actor loss",
        "Each predator's actor loss scores its own action with the other agents' actions as replayed (MADDPG's "
        "reference code): the other predators' behaviour actions of up to a million steps ago, exploration "
        "noise included, and the prey's. A critic that sees them rates the own action against teammates who "
        "no longer act that way; a decentralized critic has only averaged over them. These runs train the same "
        "DAMA and MA predators with every other agent at its current greedy action in the actor loss "
        "(`actor_loss_others: policy`, as maddpg-pytorch does), at the same settings.",
        "the others' current actions in the actor loss help",
        "with the others' current actions",
    ),
}


def ablation_claims(task: str) -> list[Claim]:
    _, _, helps, condition = ABLATIONS[task]
    out = []
    for metric_name in ("predator_return", "touches_per_episode"):
        for variant in ("DAMA", "MA"):
            out.append(
                Claim(
                    helps,
                    task,
                    metric_name,
                    {"task": task, "variant": variant},
                    {"task": "predator-prey", "variant": variant},
                )
            )
        out.append(
            Claim(
                f"{condition}, delay awareness pays among centralized variants",
                task,
                metric_name,
                {"task": task, "variant": "DAMA"},
                {"task": task, "variant": "MA"},
            )
        )
        out.append(
            Claim(
                f"the decentralized critic still learns more than the centralized one {condition}",
                task,
                metric_name,
                {"task": "predator-prey", "variant": "DA"},
                {"task": task, "variant": "DAMA"},
            )
        )
    return out


def predator_prey_findings(cells: Cells, root: Path = ROOT, step: int = 195_000) -> list[str]:
    """What the learning-speed table and the ablation say about why the centralized predators trail
    (empty until both have results)."""
    pp, ab = {"task": "predator-prey"}, {"task": PREDATOR_CRITIC_TASK}
    early = {v: curve_mean(cells, "eval_touches_per_episode", step, **pp, variant=v) for v in VARIANTS}
    ret = {v: cells.ci("predator_return", **pp, variant=v) for v in VARIANTS}
    ablated = {v: cells.ci("predator_return", **ab, variant=v) for v in ("DAMA", "MA")}
    if None in early.values() or None in ret.values() or None in ablated.values():
        return []
    helps = [cells.verdict("predator_return", {**ab, "variant": v}, {**pp, "variant": v}) for v in ("DAMA", "MA")]
    # Each centralized variant against the decentralized one that differs from it in the critic only.
    below = [
        cells.verdict("predator_return", {**pp, "variant": d}, {**ab, "variant": c})
        for c, d in (("DAMA", "DA"), ("MA", "DDPG"))
    ]
    return (
        [
            "**Predator-prey, where the centralized variants trail** (our measurements; the tables below): their "
            f"predators learn slower from the first evaluations on (seed-mean greedy touches at {step // 1000}k env "
            f"steps: DAMA {early['DAMA']:.2f}, MA {early['MA']:.2f}, against DA {early['DA']:.2f} and DDPG "
            f"{early['DDPG']:.2f}), and the frozen prey in their critics' input is not why: with critics over the "
            f"predators only they end at a predator return of {ablated['DAMA'][0]:.2f} (DAMA) and "
            f"{ablated['MA'][0]:.2f} "
            f"(MA), against {ret['DAMA'][0]:.2f} and {ret['MA'][0]:.2f} with the prey (better without it: {helps[0]}, "
            f"{helps[1]}), and DA's {ret['DA'][0]:.2f} and DDPG's {ret['DDPG'][0]:.2f} (better than DAMA and MA "
            f"without the prey: {below[0]}, {below[1]}). DAMA differs from DA, and MA from DDPG, in the critic's "
            "input alone (the other predators' observations and actions; the same actor inputs, network sizes, "
            "learning rates and updates), so here the centralized critic is what learns slower. "
            + table_settings_sentence(cells)
            + (
                "Whether its actor gradient is the noisier one: next."
                if (root / gradient_noise.GRADIENT_NOISE).is_file()
                else "Why is not measured: a harder regression on three times the input, or the other predators' "
                "replayed "
                f"actions as noise in each predator's gradient; for the second, {gradient_noise.LYU_2021}."
            ),
            "",
        ]
        + gradient_noise.findings(root, cells.families[OURS])
        + current_actions_finding(cells, ret)
    )


def table_settings_sentence(cells: Cells) -> str:
    """Predator-prey at the paper table's settings in one sentence (empty until DAMA and DA have results)."""
    t = {v: cells.ci("predator_return", task=PREDATOR_TABLE_TASK, variant=v) for v in VARIANTS}
    if t["DAMA"] is None or t["DA"] is None:
        return ""
    others = ", ".join(f"{v} {t[v][0]:.2f}" for v in ("MA", "DDPG") if t[v] is not None)
    v = cells.verdict(
        "predator_return",
        {"task": PREDATOR_TABLE_TASK, "variant": "DAMA"},
        {"task": PREDATOR_TABLE_TASK, "variant": "DA"},
    )
    effect = {"does not hold": "do not change DA's lead over DAMA", "holds": "put DAMA above DA"}.get(
        v, "leave DAMA against DA open"
    )
    return (
        f"The paper table's settings (the predators at gamma 0.99 and 2x128) {effect}: predator return DA "
        f"{t['DA'][0]:.2f}, DAMA {t['DAMA'][0]:.2f}" + (f", {others}" if others else "") + f" (DAMA > DA: {v}). "
    )


def current_actions_finding(cells: Cells, ret: dict) -> list[str]:
    """The second ablation in words: the centralized predators trained with the other agents'
    current actions in the actor loss (empty until both variants have results)."""
    cur = {v: cells.ci("predator_return", task=CURRENT_ACTIONS_TASK, variant=v) for v in ("DAMA", "MA")}
    if None in cur.values():
        return []
    pp, cur_task = {"task": "predator-prey"}, {"task": CURRENT_ACTIONS_TASK}
    helps = [cells.verdict("predator_return", {**cur_task, "variant": v}, {**pp, "variant": v}) for v in ("DAMA", "MA")]
    below = [
        cells.verdict("predator_return", {**pp, "variant": d}, {**cur_task, "variant": c})
        for c, d in (("DAMA", "DA"), ("MA", "DDPG"))
    ]
    return [
        "",
        "**The other agents' replayed actions in the actor loss** (the second ablation below): with every "
        f"other agent at its current greedy action instead, the centralized predators end at a predator "
        f"return of {cur['DAMA'][0]:.2f} (DAMA) and {cur['MA'][0]:.2f} (MA), against {ret['DAMA'][0]:.2f} "
        f"and {ret['MA'][0]:.2f} with the replayed actions (better: {helps[0]}, {helps[1]}); DA's "
        f"{ret['DA'][0]:.2f} and DDPG's {ret['DDPG'][0]:.2f} against them: {below[0]}, {below[1]} "
        "(the decentralized variant better than its centralized twin). "
        + (
            "So the replayed actions are not shown to be why the centralized critics' predators trail."
            if "holds" not in helps and "holds" in below
            else "So the replayed actions are part of why the centralized critics' predators trail."
            if "holds" in helps
            else "The tests do not yet tell whether they are why."
        ),
        "",
    ]


LEARNING_SPEED_STEPS = (65_000, 130_000, 195_000, 260_000, 390_000, 520_000, 585_000)


def learning_speed_table(cells: Cells, tasks: list[str], key: str = "eval_touches_per_episode") -> list[str]:
    """Seed means of a curve metric along training (the last evaluation at or before each step)
    per (task, variant), then the final evaluation: how fast each cell learns, not only where it ends."""
    head = " | ".join(f"{s // 1000}k" for s in LEARNING_SPEED_STEPS)
    lines = [f"| task | variant | seeds | {head} | final |", "|---" * (len(LEARNING_SPEED_STEPS) + 4) + "|"]
    for task in tasks:
        for variant in VARIANTS:
            runs = [
                r
                for r in cells.records
                if r["trial"]["labels"].get("task") == task and r["trial"]["labels"].get("variant") == variant
            ]
            if not runs:
                continue
            means = [curve_mean(cells, key, step, task=task, variant=variant) for step in LEARNING_SPEED_STEPS]
            cols = ["–" if m is None else f"{m:.2f}" for m in means]
            final = cells.values(key.removeprefix("eval_"), task=task, variant=variant)
            cols.append(f"{np.mean(final):.2f}" if final else "–")
            lines.append(f"| {task} | {variant} | {len(runs)} | " + " | ".join(cols) + " |")
    return lines


def _plot(cells: Cells, out: Path) -> Path | None:
    """Greedy team return (predator-prey: the predators' touches) along training per task and variant:
    the seed mean and the seeds' range."""
    tasks = sorted(
        {r["trial"]["labels"]["task"] for r in cells.records if "k" in r["trial"]["labels"]}
    )  # not the prey source
    if not tasks:
        return None
    fig, axes = pyplot().subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        # Predator-prey's claim is about the predators: their touches (the team return counts the prey too).
        key, ylabel = (
            ("eval_touches_per_episode", "greedy touches per episode")
            if task.startswith("predator-prey")
            else ("eval_return", "greedy team return")
        )
        for variant in ("DAMA", "MA", "DA", "DDPG"):
            runs = [r for r in cells.records if r["trial"]["labels"] == {"task": task, "variant": variant, "k": 1}]
            curves = [
                [(p["env_steps"], p[key]) for p in r["curve"] if p.get(key) is not None and np.isfinite(p[key])]
                for r in runs
            ]
            curves = [c for c in curves if c]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            x = np.array([c[i][0] for i in range(n) for c in curves[:1]])
            y = np.array([[c[i][1] for i in range(n)] for c in curves])
            ax.plot(x, y.mean(0), label=f"{variant} (n={len(curves)})")
            if len(curves) > 1:
                ax.fill_between(x, y.min(0), y.max(0), alpha=0.15)
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    return save(fig, out)


def _learning_speed(m: Measured) -> list[str]:
    if not m.cells.values("touches_per_episode", task="predator-prey"):
        return []
    return [
        "",
        "### Predator-prey: how fast each variant's predators learn",
        "",
        "Greedy touches per episode of the predators against the fixed prey along training "
        "(the mean over seeds of each run's last evaluation at or before that many env steps; "
        "the YAML's evaluation episodes), and each run's final evaluation "
        f"({FINAL_EVAL_EPISODES} episodes).",
        "",
    ] + learning_speed_table(m.cells, ["predator-prey", PREDATOR_TABLE_TASK, *ABLATIONS])


def _ablations(m: Measured) -> list[str]:
    lines = []
    for task, (title, what, _, _) in ABLATIONS.items():
        if m.cells.values("predator_return", task=task):
            lines += [
                "",
                f"### Why the centralized predators trail: {title} (an ablation)",
                "",
                "Not a claim of the paper: a test of why both centralized variants trail the decentralized "
                f"ones on predator-prey. {what}",
                "",
            ] + claims_table(m.cells, ablation_claims(task), "hypothesis (ours)")
    return lines


SECTION = Section(
    title="Fig. 4: the effect of delay awareness (k=1)",
    claims=claims,
    groups=(["task", "variant"], ["team_return", "predator_return", "touches_per_episode"]),
    findings=lambda m: predator_prey_findings(m.cells, m.root),
    analysis=lambda m: _learning_speed(m) + _ablations(m),
    after_cells=lambda m: m.canvas.plotted("fig4", lambda out: _plot(m.cells, out)),
    views=(
        View(
            "Fig. 4, communication and navigation",
            "team_return",
            ("task",),
            "variant",
            (("DAMA", "MA"), ("DAMA", "DA"), ("DAMA", "DDPG"), ("MA", "DDPG"), ("DA", "DDPG")),
            where=lambda t: t["task"] in ("communication", "navigation"),  # 5 seeds each (the table preset: 3)
        ),
        View(
            "Fig. 4, predator-prey",
            "predator_return",
            ("task",),
            "variant",
            (("DAMA", "MA"), ("DAMA", "DA"), ("DAMA", "DDPG"), ("MA", "DDPG"), ("DA", "DDPG")),
            where=lambda t: t["task"] == "predator-prey",
        ),
    ),
)
