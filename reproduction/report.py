"""``docs/reproduction.md``: the paper's claims against the campaigns' finished trials.

Each trial contributes one number per metric: its final greedy evaluation (100 episodes from a fixed
seed). A cell (e.g. navigation / DAMA) is summarised by the mean over its seeds and a 95% bootstrap
confidence interval of that mean (:func:`bootstrap_ci`: 10,000 resamples of the seeds, percentile
interval, fixed RNG seed, so the page is reproducible). A claim "A is better than B" gets a verdict
by :data:`VERDICT_RULE`; a claim against a number (e.g. "below 40%") compares A's interval with it.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from reproduction.trials import (
    CAMPAIGNS,
    CURRENT_ACTIONS_TASK,
    FINAL_EVAL_EPISODES,
    FINAL_EVAL_SEED,
    PREDATOR_CRITIC_TASK,
    PREDATOR_TABLE_TASK,
    VARIANTS,
    trials,
)
from rllib_damarl.analysis.stats import (
    binomial_ci,
    bootstrap_ci,
    bootstrap_combination_ci,
    bootstrap_crossed_ci,
    fisher_exact_fewer,
)

ROOT = Path(__file__).resolve().parents[1]  # the checkout
MIN_SEEDS = 2  # fewer finished seeds in a cell: no verdict yet

VERDICT_RULE = (
    'A claim "A is better than B" **holds** when the 95% confidence interval of A\'s mean lies entirely on '
    "the better side of B's interval (no overlap), **does not hold** when it lies entirely on the worse side, "
    'and is **inconclusive** when the two intervals overlap. A claim against a number ("below 40%") holds '
    "when A's whole interval is on the claimed side of it, does not hold when the whole interval is on the "
    f"other side, and is inconclusive otherwise. A cell with fewer than {MIN_SEEDS} finished seeds gets "
    "**pending**. Intervals: mean over seeds, 95% percentile bootstrap over seeds (10,000 resamples); for "
    "Table II's cross-play, where each run plays several cells, the two-way bootstrap that resamples the "
    "predators' runs and the prey's runs separately; for the intersection's fractions of failed runs, the exact "
    "binomial (Clopper-Pearson) interval."
)


def verdict(
    a: tuple[float, float, float] | None, b: tuple[float, float, float] | float | None, higher_is_better: bool = True
) -> str:
    """:data:`VERDICT_RULE` for "A better than B"; ``b`` an interval (mean, low, high) or a number;
    ``None`` for a cell without enough seeds."""
    if a is None or b is None:
        return "pending"
    b_low, b_high = (b, b) if isinstance(b, (int, float)) else (b[1], b[2])
    _, a_low, a_high = a
    if not higher_is_better:  # "A lower than B": mirror both
        a_low, a_high, b_low, b_high = -a_high, -a_low, -b_high, -b_low
    if a_low > b_high:
        return "holds"
    if a_high < b_low:
        return "does not hold"
    return "inconclusive"


# -- results ----------------------------------------------------------------------------------------
def results_dir(campaign: str, root: Path = ROOT) -> Path:
    return root / "docs" / "data" / "reproduction" / campaign


def load_results(campaign: str, root: Path = ROOT) -> list[dict]:
    """The campaign's result files that belong to a trial it defines (with the same overrides); other
    files beside them (Table II's cross-play) are not trial results."""
    defined = {t.name: t for t in trials(campaign)}
    out = []
    for path in sorted(results_dir(campaign, root).glob("*.json")):
        if path.stem not in defined:
            continue
        record = json.loads(path.read_text())
        trial = defined.get(record["trial"]["name"])
        if trial is None or record["trial"]["overrides"] != trial.overrides:
            continue  # a trial no longer in the campaign (or redefined): not counted
        out.append(record)
    return out


FAILED_RUN, FAILED_BELOW = "failed_run", 0.5  # a run whose greedy success rate ends below 50%
LATE_SWING, LATE_FRACTION = "late_swing", 0.4  # how far a run's greedy return moves in its last 40%


def metric(record: dict, name: str) -> float | None:
    """A trial's final greedy-evaluation mean of ``name``: ``team_return``, a task metric,
    ``predator_return`` (the predators' summed returns, predator-prey) or :data:`FAILED_RUN` (1 when
    the run's success rate is below :data:`FAILED_BELOW`, else 0: its mean over seeds is the fraction
    of failed runs) or :data:`LATE_SWING` (not a final value: the range, max - min, of the run's greedy
    evaluations of team return during training (the curve's, not the final evaluation) in its last
    :data:`LATE_FRACTION` of env steps; ``None`` with fewer than 2 of them)."""
    if name == LATE_SWING:
        start = (1 - LATE_FRACTION) * record["env_steps"]
        late = [p["eval_return"] for p in record.get("curve", []) if "eval_return" in p and p["env_steps"] >= start]
        return float(max(late) - min(late)) if len(late) >= 2 else None
    final = record["final_eval"]
    if name == "predator_return":
        returns = final.get("agent_returns", {})
        predators = [v["mean"] for aid, v in returns.items() if aid.startswith("adversary")]
        return float(sum(predators)) if predators else None
    if name == FAILED_RUN:
        success = final.get("success_rate")
        return None if success is None else float(success["mean"] < FAILED_BELOW)
    v = final.get(name)
    return None if v is None else float(v["mean"])


@dataclasses.dataclass
class Cells:
    """Final metric values grouped by cell labels."""

    records: list[dict]

    def _selected(self, metric_name: str, labels: dict) -> list[tuple[dict, float]]:
        out = []
        for r in self.records:
            if all(r["trial"]["labels"].get(k) == v for k, v in labels.items()):
                v = metric(r, metric_name)
                if v is not None:
                    out.append((r, v))
        return out

    def values(self, metric_name: str, **labels) -> list[float]:
        return [v for _, v in self._selected(metric_name, labels)]

    def ci(self, metric_name: str, **labels) -> tuple[float, float, float] | None:
        """Mean and 95% bootstrap interval over the selected trials; of :data:`FAILED_RUN` (0 or 1 per
        run) the exact binomial interval of the fraction; over cross-play pairs (records with a
        ``pair`` of runs) the two-way bootstrap that resamples each side's runs."""
        selected = self._selected(metric_name, labels)
        if len(selected) < MIN_SEEDS:
            return None
        if metric_name == FAILED_RUN:
            return binomial_ci(int(sum(v for _, v in selected)), len(selected))
        if not all("pair" in r for r, _ in selected):
            return bootstrap_ci([v for _, v in selected])
        rows = list(dict.fromkeys(r["pair"][0] for r, _ in selected))
        cols = list(dict.fromkeys(r["pair"][1] for r, _ in selected))
        m = np.full((len(rows), len(cols)), np.nan)
        for r, v in selected:
            m[rows.index(r["pair"][0]), cols.index(r["pair"][1])] = v
        if np.isnan(m).any() or len(selected) != m.size:
            raise ValueError(f"cross-play cell {labels}: not every pair of its {len(rows)} x {len(cols)} runs once")
        return bootstrap_crossed_ci(m)


@dataclasses.dataclass
class Claim:
    """The paper says ``a`` is better than ``b`` (a cell) or than a number, on ``metric``."""

    quote: str
    row: str  # where, in words
    metric: str
    a: dict
    b: dict | float
    higher_is_better: bool = True


def _fmt(ci: tuple[float, float, float] | None, n: int, scale: float = 1.0) -> str:
    if ci is None:
        return f"({n} seed{'s' if n != 1 else ''})"
    m, lo, hi = (x * scale for x in ci)
    return f"{m:.2f} [{lo:.2f}, {hi:.2f}] (n={n})"


def _label(d: dict) -> str:
    return " ".join(str(v) for v in d.values())


def claims_table(cells: Cells, claims: list[Claim], whose: str = "paper's claim") -> list[str]:
    lines = [
        f"| {whose} | where | metric | A | A: mean [95% CI] | B | B: mean [95% CI] | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        a_ci = cells.ci(c.metric, **c.a)
        a_n = len(cells.values(c.metric, **c.a))
        if isinstance(c.b, dict):
            b_ci, b_text, b_name = cells.ci(c.metric, **c.b), None, _label(c.b)
            b_text = _fmt(b_ci, len(cells.values(c.metric, **c.b)))
        else:
            b_ci, b_text, b_name = float(c.b), f"{c.b:g}", "the number"
        better = "higher" if c.higher_is_better else "lower"
        lines.append(
            f"| {c.quote} | {c.row} | {c.metric} ({better} is better) | {_label(c.a)} | "
            f"{_fmt(a_ci, a_n)} | {b_name} | {b_text} | **{verdict(a_ci, b_ci, c.higher_is_better)}** |"
        )
    return lines


def _side(labels: dict, keys: list[str]) -> str:
    return " ".join(
        str(labels[k]) if k in ("variant", "predators", "prey") else f"{k}={labels[k]}" for k in keys if k in labels
    )


def claim_in_words(c: Claim) -> str:
    """ "A > B" (or "<" where lower is better) in the labels that tell A from B."""
    op = ">" if c.higher_is_better else "<"
    if not isinstance(c.b, dict):
        return f"{_label(c.a)} {op} {c.b:g}"
    diff = [k for k in dict.fromkeys([*c.a, *c.b]) if c.a.get(k) != c.b.get(k)]
    return f"{_side(c.a, diff)} {op} {_side(c.b, diff)}"


VERDICTS = ("holds", "does not hold", "inconclusive", "pending")


def verdict_summary(cells: Cells, claims: list[Claim]) -> list[str]:
    """The claims table in a few lines: how many comparisons got each verdict, and which, by where
    and metric."""
    by: dict[str, dict[str, list[str]]] = {v: {} for v in VERDICTS}
    for c in claims:
        b = cells.ci(c.metric, **c.b) if isinstance(c.b, dict) else float(c.b)
        v = verdict(cells.ci(c.metric, **c.a), b, c.higher_is_better)
        by[v].setdefault(f"{c.row} ({c.metric})", []).append(claim_in_words(c))
    plural = {"holds": "hold", "does not hold": "do not hold"}
    counts = ", ".join(
        f"{n} {plural.get(v, v) if n != 1 else v}" for v in VERDICTS if (n := sum(map(len, by[v].values())))
    )
    lines = [f"**In short** (by the verdict rule, over the {len(claims)} comparisons of the table below): {counts}."]
    for v in VERDICTS:
        if by[v]:
            lines.append(f"- **{v}**: " + "; ".join(f"{where}: {', '.join(items)}" for where, items in by[v].items()))
    return lines


def _row_order(key: tuple) -> tuple:
    """A table row's sort key: numbers in numeric order (k=2 before k=10), then text, then empty cells."""
    return tuple(
        (0, x, "")
        if isinstance(x, (int, float)) and not isinstance(x, bool)
        else (1, 0, str(x))
        if x is not None
        else (2, 0, "")
        for x in key
    )


def cells_table(cells: Cells, group_keys: list[str], metrics: list[str]) -> list[str]:
    rows: dict[tuple, None] = {}
    for r in cells.records:
        rows[tuple(r["trial"]["labels"].get(k) for k in group_keys)] = None
    lines = ["| " + " | ".join(group_keys + metrics) + " |", "|" + "---|" * (len(group_keys) + len(metrics))]
    for key in sorted(rows, key=_row_order):
        labels = dict(zip(group_keys, key))
        vals = []
        for m in metrics:
            v = cells.values(m, **labels)
            ci = bootstrap_ci(v) if v else None
            vals.append("–" if ci is None else _fmt(ci, len(v)))
        lines.append("| " + " | ".join(str(x) for x in key) + " | " + " | ".join(vals) + " |")
    return lines


def per_seed_table(cells: Cells, group_keys: list[str], metrics: list[str], scale: float = 100.0) -> list[str]:
    """Per cell, each metric's value per seed ("99 / 3 / 1", seeds in order, x ``scale``): where the
    seeds split into outcomes far apart, a mean and its interval alone hide it."""
    rows: dict[tuple, dict[int, dict]] = {}
    for r in cells.records:
        rows.setdefault(tuple(r["trial"]["labels"].get(k) for k in group_keys), {})[r["seed"]] = r
    lines = [
        "| " + " | ".join(group_keys + [f"{m} per seed" for m in metrics] + ["seeds"]) + " |",
        "|" + "---|" * (len(group_keys) + len(metrics) + 1),
    ]
    for key in sorted(rows, key=_row_order):
        by_seed = [rows[key][seed] for seed in sorted(rows[key])]
        vals = [
            " / ".join("–" if (v := metric(r, m)) is None else f"{v * scale:.0f}" for r in by_seed) for m in metrics
        ]
        lines.append(
            "| "
            + " | ".join(str(x) for x in key)
            + " | "
            + " | ".join(vals)
            + f" | {', '.join(str(seed) for seed in sorted(rows[key]))} |"
        )
    return lines


# -- the claims of each campaign -------------------------------------------------------------------
FIG4_QUOTE = '"DAMA outperforms other algorithms in all 3 tasks [...] while the vanilla DDPG has the worst performance"'
FIG4_CENTRAL = '"The result of cooperation communication shows the importance of centralized training"'
FIG5_QUOTE = (
    '"In most cases, the delay-aware algorithm maintains higher performance than the delay-unaware '
    'algorithm, and the performance gap gets more significant as the delay time increases"'
)
FIG5_DEGRADE = '"as the delay time increases, both delay-aware and delay-unaware algorithms get degraded performance"'
FIG5_EXCEPTION = (
    '"The only exception is in Fig. 5c when the delay time is less than 0.2 seconds. The performance '
    'of the delay-unaware algorithm is slightly better"'
)
FIG5_KS = (1, 2, 4, 7, 10)  # the delays DAMA and MA each run at (k=0 is one run of both)
INT_QUOTE = '"delay-awareness drastically improves the performance of vehicles, both in success rate and crash rate"'
INT_SETTINGS = (
    "Settings: `rllib_damarl/tuned_examples/intersection.yaml` (150k env steps; `docs/results.md` gives the study "
    "behind it). It keeps the paper preset's networks, learning rates, tau and batch, and departs from the paper "
    "where the study found it necessary on this task: decisions at 5 Hz, a clock in the observation, the time-out as "
    "a terminal failure (reward -1), gamma 0.99, one update per 10 env steps, exploration 0.4 annealed to a floor "
    'of 0.2. The reproduction rows ("paper (single critics)") turn off TD3\'s additions (`twin_q: false`, '
    "`target_action_noise: 0`), the extension rows keep them, and the control is MA with twin critics and no "
    "target smoothing. The study's runs ran at older code, whose random stream differs (fused Adam, the learner's own "
    "target-smoothing noise): they are other draws of the same settings, not these trials (`docs/results.md`, "
    '"Which code the reproduction campaigns ran").'
)
INT_MA40 = '"under 0.8 seconds delay, the success rate is less than 40%" (delay-unaware)'


def fig4_claims() -> list[Claim]:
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
FIG4_ABLATIONS = {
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


def fig4_ablation_claims(task: str) -> list[Claim]:
    _, _, helps, condition = FIG4_ABLATIONS[task]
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


def _curve_mean(cells: Cells, key: str, step: int, **labels) -> float | None:
    """The seed mean of each run's last ``key`` at or before ``step`` env steps (None unless every run has one)."""
    runs = [r for r in cells.records if all(r["trial"]["labels"].get(k) == v for k, v in labels.items())]
    last = [[p[key] for p in r["curve"] if p.get(key) is not None and p["env_steps"] <= step] for r in runs]
    return float(np.mean([v[-1] for v in last])) if runs and all(last) else None


def predator_prey_findings(cells: Cells, root: Path = ROOT, step: int = 195_000) -> list[str]:
    """What the learning-speed table and the ablation say about why the centralized predators trail
    (empty until both have results)."""
    pp, ab = {"task": "predator-prey"}, {"task": PREDATOR_CRITIC_TASK}
    early = {v: _curve_mean(cells, "eval_touches_per_episode", step, **pp, variant=v) for v in VARIANTS}
    ret = {v: cells.ci("predator_return", **pp, variant=v) for v in VARIANTS}
    ablated = {v: cells.ci("predator_return", **ab, variant=v) for v in ("DAMA", "MA")}
    if None in early.values() or None in ret.values() or None in ablated.values():
        return []
    helps = [verdict(ablated[v], ret[v]) for v in ("DAMA", "MA")]
    # Each centralized variant against the decentralized one that differs from it in the critic only.
    below = [verdict(ret[d], ablated[c]) for c, d in (("DAMA", "DA"), ("MA", "DDPG"))]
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
                if (root / GRADIENT_NOISE).is_file()
                else "Why is not measured: a harder regression on three times the input, or the other predators' "
                "replayed "
                f"actions as noise in each predator's gradient; for the second, {LYU_2021}."
            ),
            "",
        ]
        + gradient_noise_table(root)
        + current_actions_finding(cells, ret)
    )


def table_settings_sentence(cells: Cells) -> str:
    """Predator-prey at the paper table's settings in one sentence (empty until DAMA and DA have results)."""
    t = {v: cells.ci("predator_return", task=PREDATOR_TABLE_TASK, variant=v) for v in VARIANTS}
    if t["DAMA"] is None or t["DA"] is None:
        return ""
    others = ", ".join(f"{v} {t[v][0]:.2f}" for v in ("MA", "DDPG") if t[v] is not None)
    v = verdict(t["DAMA"], t["DA"])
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
    helps = [verdict(cur[v], ret[v]) for v in ("DAMA", "MA")]
    below = [verdict(ret[d], cur[c]) for c, d in (("DAMA", "DA"), ("MA", "DDPG"))]
    return [
        "",
        "**The other agents' replayed actions in the actor loss** (the second ablation below): with every "
        f"other agent at its current greedy action instead, the centralized predators end at a predator "
        f"return of {cur['DAMA'][0]:.2f} (DAMA) and {cur['MA'][0]:.2f} (MA), against {ret['DAMA'][0]:.2f} "
        f"and {ret['MA'][0]:.2f} with the replayed actions (better: {helps[0]}, {helps[1]}); DA's "
        f"{ret['DA'][0]:.2f} and DDPG's {ret['DDPG'][0]:.2f} against them: {below[0]}, {below[1]} "
        "(by the verdict rule, the decentralized variant better than its centralized twin). "
        + (
            "So the replayed actions are not shown to be why the centralized critics' predators trail."
            if "holds" not in helps and "holds" in below
            else "So the replayed actions are part of why the centralized critics' predators trail."
            if "holds" in helps
            else "The intervals do not yet tell whether they are why."
        ),
        "",
    ]


GRADIENT_NOISE = Path("docs") / "data" / "predator_gradient_noise.json"
LYU_2021 = (
    'Lyu et al. ("Contrasting Centralized and Decentralized Critics in Multi-Agent Reinforcement '
    'Learning", AAMAS 2021) find in general that a centralized critic is not strictly better than a '
    "decentralized one and can raise the variance of the policy gradient"
)


def gradient_noise_table(root: Path) -> list[str]:
    """``experiments/predator_gradient_noise.py``'s results (empty if none): per variant and point, the
    seed mean [95% CI] of the predators' actor-gradient SNR (and its norm at the last point), and by
    the verdict rule whether each decentralized variant's SNR is above that of the centralized one
    that differs from it in the critic only."""
    path = root / GRADIENT_NOISE
    runs = json.loads(path.read_text())["runs"] if path.is_file() else []
    if not runs:
        return []
    at = runs[0]["at"]
    ci, rows = _per_variant(runs, at, ("snr",), ("grad_norm", 1000))
    lines = [
        "| variant | seeds | " + " | ".join(f"SNR at {a // 1000}k" for a in at) + " | gradient norm at "
        f"{at[-1] // 1000}k (x 1e-3) |",
        "|---" * (len(at) + 3) + "|",
    ] + rows
    verdicts = _twin_verdicts(ci["snr"])
    fit = critic_fit_table(runs, at)
    if verdicts and all(v[-1] == "holds" for v in verdicts.values()):
        reading = "so the centralized critics' noisier actor gradient is one reason they learn slower."
    else:
        apart = _where_holds(verdicts, at, "'s SNR is above ")
        reading = (
            f"so the minibatch noise of the actor gradient "
            f"{f'tells them apart only where {apart}' if apart else 'does not tell them apart at these seeds'}, and it "
            "is not shown to be why they learn slower (the gradient's norm does not matter to Adam, the "
            "optimizer here, which divides each gradient by its running scale)"
            + (
                "."
                if fit
                else "; what is left is the direction of the centralized critic's gradient (its "
                "bias; the replayed actions of the other agents are one source of it, tested by the second "
                "ablation below) or a harder regression on three times the input."
            )
        )
    return (
        [
            "**The predators' actor-gradient noise** (`experiments/predator_gradient_noise.py`, the fig4 trials' "
            "settings, trained again to each point): the minibatch gradient of the predators' actor loss on each "
            "run's own replay, as training takes it, over 64 minibatches of 1024; its signal-to-noise ratio "
            "|mean g|^2 / mean |g - mean g|^2 (the lower, the more updates the same progress takes) and its mean "
            "norm. By the verdict rule: " + _in_words(verdicts, at, "'s SNR above ") + f"; {reading} For comparison, "
            f"{LYU_2021}.",
            "",
        ]
        + lines
        + [""]
        + fit
    )


def _per_variant(
    runs: list[dict], at: list[int], keys: tuple[str, ...], last: tuple[str, float] | None = None
) -> tuple[dict[str, dict[str, list]], list[str]]:
    """Per variant with runs that measured ``keys`` at the points ``at``: key -> variant -> the seed mean
    [95% CI] at each point, and a table row per variant with those (key by key) and, with ``last`` =
    (key, scale), that key at the last point x scale."""
    ci: dict[str, dict[str, list]] = {key: {} for key in keys}
    rows = []
    for variant in VARIANTS:
        mine = [
            r
            for r in runs
            if r["variant"] == variant and r["at"] == at and all(key in point for point in r["points"] for key in keys)
        ]
        if not mine:
            continue
        cells = []
        for key in keys:
            ci[key][variant] = [
                bootstrap_ci(v) if len(v) >= MIN_SEEDS else None
                for v in ([r["points"][i][key] for r in mine] for i in range(len(at)))
            ]
            cells += [_fmt(c, len(mine)) for c in ci[key][variant]]
        if last is not None:
            v = [r["points"][-1][last[0]] for r in mine]
            cells.append(_fmt(bootstrap_ci(v) if len(v) >= MIN_SEEDS else None, len(v), last[1]))
        rows.append(f"| {variant} | {len(mine)} | " + " | ".join(cells) + " |")
    return ci, rows


TWINS = (
    ("DA", "DAMA"),
    ("DDPG", "MA"),
)  # each decentralized variant and the centralized one it differs from in the critic only


def _twin_verdicts(ci: dict[str, list], higher_is_better: bool = True) -> dict[str, list[str]]:
    """Per twin pair present, "decentralized from centralized" -> the verdict of "decentralized better" at each
    point."""
    return {
        f"{d} from {c}": [verdict(x, y, higher_is_better) for x, y in zip(ci[d], ci[c])]
        for d, c in TWINS
        if d in ci and c in ci
    }


def _in_words(verdicts: dict[str, list[str]], at: list[int], relation: str) -> str:
    return "; ".join(
        f"{pair.split(' from ')[0]}{relation}{pair.split(' from ')[1]}'s: "
        + ", ".join(f"{v} at {a // 1000}k" for a, v in zip(at, vs))
        for pair, vs in verdicts.items()
    )


def _where_holds(verdicts: dict[str, list[str]], at: list[int], relation: str) -> str:
    """The pairs whose verdict holds at some point, with those points ("DA's SNR above DAMA's at 130k"
    for ``relation`` "'s SNR above "); "" if none."""
    return ", ".join(
        f"{pair.split(' from ')[0]}{relation}{pair.split(' from ')[1]}'s at "
        + " and ".join(f"{a // 1000}k" for a, v in zip(at, vs) if v == "holds")
        for pair, vs in verdicts.items()
        if "holds" in vs
    )


def critic_fit_table(runs: list[dict], at: list[int]) -> list[str]:
    """The same experiment's critic fit (empty for runs recorded without it): per variant and point, the
    seed mean [95% CI] of the fraction of the TD targets' variance the predators' critic leaves
    unexplained on held-out greedy episodes and on its replay, and by the verdict rule whether each
    decentralized variant's critic fits better than its centralized twin's, on each."""
    keys = ("heldout_unexplained", "train_unexplained")
    ci, rows = _per_variant(runs, at, keys)
    if not rows:
        return []
    lines = [
        "| variant | seeds | "
        + " | ".join(f"{where} unexplained at {a // 1000}k" for where in ("held-out", "replay") for a in at)
        + " |",
        "|---" * (2 * len(at) + 2) + "|",
    ] + rows
    heldout, replay = (_twin_verdicts(ci[key], higher_is_better=False) for key in keys)
    better = [pair for pair, vs in heldout.items() if "holds" in vs]
    worse = [pair for pair, vs in heldout.items() if "does not hold" in vs]
    left = (
        "what is left is the direction of the centralized critic's action gradient (its bias), which a fit "
        "of the values does not measure."
    )
    if heldout and len(better) == len(heldout) and not worse:
        reading = (
            "so the centralized critics fit the predators' values worse on episodes they were not trained "
            "on: a harder regression on three times the input is one reason their actors learn slower."
        )
    elif worse and not better:
        reading = (
            "so on held-out episodes the centralized critics fit at least as well, and a harder regression "
            f"is not why their actors learn slower; {left}"
        )
    else:
        on_replay = _where_holds(replay, at, "'s critic fits better than ")
        reading = (
            "so on held-out episodes the critics' fit does not tell the centralized and the decentralized "
            "ones apart at these seeds"
            + (
                f" (on their own replay, {on_replay}: the "
                "centralized one fits the data it trains on less closely, yet no worse where it was not "
                "trained)"
                if on_replay
                else ""
            )
            + f", and a harder regression is not shown to be why the centralized actors learn slower; {left}"
        )
    return (
        [
            "**The predators' critic fit** (the same experiment and points): the TD errors Q(z) - y with the "
            "learner's own targets y = r + gamma (1 - term) Q'(z'), as the fraction of the targets' variance left "
            "unexplained, mean (Q - y)^2 / var y (0: a perfect fit, 1: no better than a constant), on 100 held-out "
            "greedy episodes from the evaluation seeds (never in the replay) and on 64 replay minibatches of 1024. "
            "By the verdict rule (lower is better), on the held-out episodes: "
            + _in_words(heldout, at, "'s critic fits better than ")
            + "; on replay: "
            + _in_words(replay, at, "'s critic fits better than ")
            + f"; {reading}",
            "",
        ]
        + lines
        + [""]
    )


def fig5_claims() -> list[Claim]:
    out = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            for k in FIG5_KS:
                where = f"{task}, dt {dt} s, k={k} ({k * dt:.1f} s)"
                cell = {"task": task, "dt": dt, "k": k}
                if task == "navigation" and dt == 0.1 and k * dt < 0.2 - 1e-9:
                    out.append(
                        Claim(
                            FIG5_EXCEPTION, where, "team_return", {**cell, "variant": "MA"}, {**cell, "variant": "DAMA"}
                        )
                    )
                else:
                    out.append(
                        Claim(FIG5_QUOTE, where, "team_return", {**cell, "variant": "DAMA"}, {**cell, "variant": "MA"})
                    )
            for variant in ("DAMA", "MA"):
                out.append(
                    Claim(
                        FIG5_DEGRADE,
                        f"{task}, dt {dt} s: k=0 vs k=10",
                        "team_return",
                        {"task": task, "dt": dt, "k": 0},
                        {"task": task, "dt": dt, "k": 10, "variant": variant},
                    )
                )
    return out


def fig5_gap(cells: Cells, task: str, dt: float, ks: tuple[int, ...]) -> tuple[tuple[float, float, float] | None, int]:
    """The DAMA - MA gap in greedy team return at one delay (``ks = (k,)``: DAMA's seed mean minus MA's)
    or its growth between two (``ks = (k_hi, k_lo)``: gap(k_hi) - gap(k_lo)), with its 95% bootstrap
    interval (each variant's seeds at each delay resampled on their own), and the fewest seeds of the
    groups it uses: ``None`` for the interval while one has fewer than :data:`MIN_SEEDS`."""
    groups = [cells.values("team_return", task=task, dt=dt, k=k, variant=v) for k in ks for v in ("DAMA", "MA")]
    weights = [1, -1, -1, 1][: len(groups)]
    n = min(map(len, groups))
    return (bootstrap_combination_ci(groups, weights) if n >= MIN_SEEDS else None), n


def fig5_gap_table(cells: Cells) -> list[str]:
    """The paper's "the performance gap gets more significant as the delay time increases": per panel,
    the gap DAMA - MA at each k and its growth gap(k=10) - gap(k=1) (:func:`fig5_gap`), judged against 0
    by the rule's "claim against a number"."""
    lines = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            if not cells.values("team_return", task=task, dt=dt):
                continue
            cols = [_fmt(*fig5_gap(cells, task, dt, (k,))) for k in FIG5_KS]
            growth, n = fig5_gap(cells, task, dt, (FIG5_KS[-1], FIG5_KS[0]))
            lines.append(
                f"| {task} | {dt} | " + " | ".join(cols) + f" | {_fmt(growth, n)} | **{verdict(growth, 0.0)}** |"
            )
    if not lines:
        return []
    head = " | ".join(f"k={k}" for k in FIG5_KS)
    return [
        "",
        "### The DAMA - MA gap along the delay",
        "",
        f"{FIG5_QUOTE}: the gap in greedy team return (DAMA's seed mean minus MA's, 95% bootstrap interval "
        "with each variant's seeds resampled on their own; n: the fewer seeds of the two) at each delay, and "
        f"whether it grows from k={FIG5_KS[0]} to k={FIG5_KS[-1]} (gap(k={FIG5_KS[-1]}) - gap(k={FIG5_KS[0]}) "
        "against 0, by the rule's claim against a number).",
        "",
        f"| task | dt | {head} | growth k={FIG5_KS[0]} to {FIG5_KS[-1]} | the gap grows |",
        "|---|---|" + "---|" * (len(FIG5_KS) + 2),
    ] + lines


def fig5_swing_table(cells: Cells) -> list[str]:
    """How much each run's greedy team return still moves late in training (:data:`LATE_SWING`), per
    panel and variant: the mean over the runs at k=1..10 with its 95% bootstrap interval over those
    runs, and k=0's run alone. A final evaluation is one draw from that movement."""
    lines = []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            k0 = cells.values(LATE_SWING, task=task, dt=dt, k=0)
            cols = []
            for variant in ("DAMA", "MA"):
                runs = [x for k in FIG5_KS for x in cells.values(LATE_SWING, task=task, dt=dt, k=k, variant=variant)]
                cols.append(_fmt(bootstrap_ci(runs) if len(runs) >= MIN_SEEDS else None, len(runs)))
            if k0 or any(not c.startswith("(0 ") for c in cols):
                lines.append(
                    f"| {task} | {dt} | {_fmt(bootstrap_ci(k0) if len(k0) >= MIN_SEEDS else None, len(k0))} | "
                    + " | ".join(cols)
                    + " |"
                )
    if not lines:
        return []
    return [
        "",
        "### How much a run's greedy return still moves late in training",
        "",
        "Not a claim of the paper: a measurement of how settled the runs are. Per run, the range (max - min) "
        f"of its greedy evaluations of team return (the YAML's evaluation episodes) during its last "
        f"{LATE_FRACTION:.0%} of env steps; per panel and variant, the mean over its runs at "
        f"k={FIG5_KS[0]}..{FIG5_KS[-1]} (n: runs) with the 95% bootstrap interval over those runs, and the "
        "k=0 runs' (one run per seed serves both variants). A run's final evaluation is one draw from this "
        "movement, so a wide range makes its cell's interval wide.",
        "",
        f"| task | dt | k=0 | DAMA, k={FIG5_KS[0]}..{FIG5_KS[-1]} | MA, k={FIG5_KS[0]}..{FIG5_KS[-1]} |",
        "|---|---|---|---|---|",
    ] + lines


FIG5_SHORT_KS = (0, 1, 2)  # the delays where the paper itself sees MA keep up (Fig. 5c)
FIG5_ALONG = (0.25, 0.5, 0.75, 1.0)  # points along a Fig. 5 run, as fractions of its env steps


def _fig5_along(cells: Cells, **labels) -> list[float | None]:
    """Seed means of the greedy team return (the curve's evaluations) at :data:`FIG5_ALONG` of the
    selected runs' env steps (:func:`_curve_mean`)."""
    runs = [r for r in cells.records if all(r["trial"]["labels"].get(k) == v for k, v in labels.items())]
    total = max(r["env_steps"] for r in runs)
    return [_curve_mean(cells, "eval_return", int(f * total), **labels) for f in FIG5_ALONG]


def fig5_short_delays(cells: Cells) -> list[str]:
    """Where MA keeps up with DAMA: per panel the learning along training at k=0..2, and for each panel
    where MA ends above DAMA at k=1 or 2 (by the verdict rule) what the cells say about why: the cost
    of the delay to MA (k=0 against its k) and DAMA against MA at the same delay, which, as DAMA's
    input holds MA's, is not a cost of information."""
    rows, findings = [], []
    for task in ("communication", "navigation"):
        for dt in (0.1, 0.2):
            along = {}
            for k in FIG5_SHORT_KS:
                for variant in (None,) if k == 0 else ("DAMA", "MA"):
                    labels = {"task": task, "dt": dt, "k": k, **({"variant": variant} if variant else {})}
                    final = cells.values("team_return", **labels)
                    if not final:
                        continue
                    along[k, variant] = _fig5_along(cells, **labels)
                    rows.append(
                        f"| {task} | {dt} | {k} | {variant or 'both'} | {len(final)} | "
                        + " | ".join("–" if m is None else f"{m:.2f}" for m in along[k, variant])
                        + f" | {np.mean(final):.2f} |"
                    )
            k0 = cells.ci("team_return", task=task, dt=dt, k=0)
            ma, dama = (
                {k: cells.ci("team_return", task=task, dt=dt, k=k, variant=v) for k in FIG5_SHORT_KS[1:]}
                for v in ("MA", "DAMA")
            )
            behind = [k for k in ma if verdict(ma[k], dama[k]) == "holds"]
            if not behind or k0 is None:
                continue
            cost = "; ".join(f"k=0 > k={k} MA: {verdict(k0, ma[k])}" for k in behind)
            ends = ", ".join(f"k={k}: {dama[k][0]:.2f} against {ma[k][0]:.2f}" for k in behind)
            ahead = [
                k
                for k in behind
                if all(a is not None and b is not None and b > a for a, b in zip(along[k, "DAMA"], along[k, "MA"]))
            ]
            findings.append(
                f"**{task}, dt {dt} s: MA ends above DAMA at k={', '.join(map(str, behind))}.** MA's greedy return at "
                f"k=0 and there: {k0[0]:.2f}, "
                + ", ".join(f"{ma[k][0]:.2f}" for k in behind)
                + f" ({cost}): "
                + (
                    "so this much delay costs the delay-unaware policy no return that these seeds can tell. "
                    if all(verdict(k0, ma[k]) != "holds" for k in behind)
                    else "MA pays for the delay, yet less than DAMA. "
                )
                + "DAMA's "
                "input holds MA's observation and the pending actions, so the best DAMA policy at a delay is at least "
                f"as good as the best MA policy there; DAMA ending below MA at the same delay ({ends}) is therefore a "
                "cost of learning from the larger input at this budget, not of missing information"
                + (
                    f"; MA is ahead at every point along training at k={', '.join(map(str, ahead))} (the seed means "
                    "below)."
                    if ahead
                    else "."
                )
            )
    if not rows:
        return []
    head = " | ".join(f"{f:.0%}" for f in FIG5_ALONG)
    return (
        [
            "",
            "### Short delays: where MA keeps up",
            "",
            "Not a claim of the paper: how DAMA and MA learn where the delay is short. Greedy team return along "
            "training at k=0..2 (the seed mean of each run's last evaluation at or before that fraction of its env "
            "steps; the YAML's evaluation episodes), and the final evaluation's seed mean "
            f"({FINAL_EVAL_EPISODES} episodes).",
            "",
        ]
        + [line for f in findings for line in (f, "")]
        + [f"| task | dt | k | variant | seeds | {head} | final |", "|---" * (len(FIG5_ALONG) + 6) + "|"]
        + rows
    )


def intersection_claims() -> list[Claim]:
    out = []
    for algorithm in ("paper (single critics)", "TD3 extension"):
        for delay in (0.4, 0.8):
            cell = {"algorithm": algorithm, "delay_s": delay}
            out.append(
                Claim(
                    INT_QUOTE,
                    f"{algorithm}, {delay} s",
                    "success_rate",
                    {**cell, "variant": "DAMA"},
                    {**cell, "variant": "MA"},
                )
            )
            out.append(
                Claim(
                    INT_QUOTE,
                    f"{algorithm}, {delay} s",
                    "crash_rate",
                    {**cell, "variant": "DAMA"},
                    {**cell, "variant": "MA"},
                    higher_is_better=False,
                )
            )
        out.append(
            Claim(
                INT_MA40,
                f"{algorithm}, 0.8 s",
                "success_rate",
                {"algorithm": algorithm, "delay_s": 0.8, "variant": "MA"},
                0.4,
                higher_is_better=False,
            )
        )
    control = {"algorithm": "control: twin critics, no smoothing", "variant": "MA"}
    for delay in (0.4, 0.8):
        out.append(
            Claim(
                INT_QUOTE + " (against the control)",
                f"{delay} s: TD3 DAMA vs MA + twin critics",
                "success_rate",
                {"algorithm": "TD3 extension", "delay_s": delay, "variant": "DAMA"},
                {**control, "delay_s": delay},
            )
        )
    return out


INT_FAILED = (
    "**How often a run fails** (our hypothesis, formed after the first seeds, not the paper's claim). "
    "The seeds' outcomes split: most runs end above 90% success and some end stuck (vehicles that "
    "never cross) or crashing, so a mean over five seeds mostly counts the failed runs and its interval "
    "is wide. This table compares how often runs fail: a run fails when its greedy success rate ends below "
    f"{FAILED_BELOW:.0%}; the fraction of failed runs is pooled over both delays (and, in the last rows, "
    "over the algorithms: every delay-aware run against every delay-unaware one, the control included). "
    "The interval of a fraction of runs is the exact binomial (Clopper-Pearson) 95% interval, not the "
    "bootstrap (which collapses to [0, 0] for a fraction with no failed run); the verdict rule is the "
    "same."
)


def intersection_failure_claims() -> list[Claim]:
    """DAMA's runs fail less often than MA's: per algorithm over both delays (TD3 also against the
    control), then over every algorithm per delay and over both."""
    quote = "delay-aware runs fail less often"
    out = [
        Claim(
            quote,
            f"{algorithm}, 0.4 and 0.8 s",
            FAILED_RUN,
            {"algorithm": algorithm, "variant": "DAMA"},
            {"algorithm": algorithm, "variant": "MA"},
            higher_is_better=False,
        )
        for algorithm in ("paper (single critics)", "TD3 extension")
    ]
    out.append(
        Claim(
            quote,
            "TD3 DAMA vs MA + twin critics, 0.4 and 0.8 s",
            FAILED_RUN,
            {"algorithm": "TD3 extension", "variant": "DAMA"},
            {"algorithm": "control: twin critics, no smoothing", "variant": "MA"},
            higher_is_better=False,
        )
    )
    for delay in (0.4, 0.8):
        out.append(
            Claim(
                quote,
                f"every algorithm, {delay} s",
                FAILED_RUN,
                {"delay_s": delay, "variant": "DAMA"},
                {"delay_s": delay, "variant": "MA"},
                higher_is_better=False,
            )
        )
    out.append(
        Claim(
            quote,
            "every algorithm, 0.4 and 0.8 s",
            FAILED_RUN,
            {"variant": "DAMA"},
            {"variant": "MA"},
            higher_is_better=False,
        )
    )
    return out


def failure_counts_line(cells: Cells, claims: list[Claim]) -> str:
    """The failed-run claims as counts, each with Fisher's one-sided exact p-value (A fails less
    often than B), a test beside the interval verdicts."""
    parts, ps = [], []
    for c in claims:
        a, b = cells.values(c.metric, **c.a), cells.values(c.metric, **c.b)
        if not a or not b:
            continue
        a_failed, b_failed = int(sum(a)), int(sum(b))
        ps.append(fisher_exact_fewer(a_failed, len(a), b_failed, len(b)))
        parts.append(f"{c.row}: {a_failed} of {len(a)} against {b_failed} of {len(b)}, p = {ps[-1]:.3f}")
    if not parts:
        return ""
    level = 0.05 / len(ps)  # Bonferroni: the tests are of one hypothesis, formed after the first seeds
    return (
        "Failed runs, A against B, with Fisher's one-sided exact test that A's runs fail less often "
        "(a test of the difference itself, where the verdict rule asks two intervals not to overlap): "
        + "; ".join(parts)
        + f". These are {len(ps)} tests of one post-hoc hypothesis: p < 0.05 in {sum(p < 0.05 for p in ps)}, "
        f"below the Bonferroni level 0.05 / {len(ps)} = {level:.3f} in {sum(p < level for p in ps)}."
    )


T2_BEST = (
    '"with any delay time, the DAMA predator gets the highest touch number against the DDPG prey, '
    'while the DDPG predator gets the lowest touch number against the DAMA prey"'
)
T2_SHIFT = (
    '"When the delay time is relatively small as 0.2 s, the improvement of predator policies by utilizing '
    "multi-agent centralized training is larger than delay-awareness. When the delay time grows to 0.6 s, "
    'however, the situation is reversed"'
)

# The paper's Table II: touches per episode (mean, std), delay -> prey's variant -> predators' variant.
PAPER_TABLE2 = {
    0.2: {
        "DAMA": {"DAMA": (10.3, 2.1), "MA": (9.6, 2.0), "DA": (8.5, 1.9), "DDPG": (8.1, 1.8)},
        "MA": {"DAMA": (12.1, 2.3), "MA": (10.1, 2.1), "DA": (9.0, 2.1), "DDPG": (8.5, 1.8)},
        "DA": {"DAMA": (15.8, 2.9), "MA": (13.2, 2.7), "DA": (9.7, 2.0), "DDPG": (8.8, 1.8)},
        "DDPG": {"DAMA": (17.0, 3.2), "MA": (14.9, 2.9), "DA": (11.4, 2.2), "DDPG": (9.1, 1.9)},
    },
    0.4: {
        "DAMA": {"DAMA": (10.1, 1.9), "MA": (8.6, 1.7), "DA": (8.2, 1.7), "DDPG": (7.3, 1.6)},
        "MA": {"DAMA": (14.2, 2.8), "MA": (9.5, 2.0), "DA": (9.0, 1.8), "DDPG": (7.9, 1.8)},
        "DA": {"DAMA": (14.9, 2.9), "MA": (10.7, 2.2), "DA": (9.5, 1.9), "DDPG": (8.2, 1.8)},
        "DDPG": {"DAMA": (17.6, 3.3), "MA": (14.5, 2.9), "DA": (13.1, 2.5), "DDPG": (8.8, 1.9)},
    },
    0.6: {
        "DAMA": {"DAMA": (9.6, 1.9), "MA": (6.9, 1.7), "DA": (7.6, 1.7), "DDPG": (5.9, 1.6)},
        "MA": {"DAMA": (16.0, 3.1), "MA": (8.8, 2.0), "DA": (12.5, 2.4), "DDPG": (7.4, 1.7)},
        "DA": {"DAMA": (13.7, 2.9), "MA": (7.5, 1.7), "DA": (9.3, 1.9), "DDPG": (6.2, 1.6)},
        "DDPG": {"DAMA": (19.2, 3.8), "MA": (13.5, 2.8), "DA": (16.8, 3.4), "DDPG": (8.3, 1.8)},
    },
}


def table2_claims() -> list[Claim]:
    out = []
    for d in (0.2, 0.4, 0.6):
        for other in ("MA", "DA", "DDPG"):
            out.append(
                Claim(
                    T2_BEST,
                    f"{d} s, against the DDPG prey",
                    "touches_per_episode",
                    {"delay_s": d, "predators": "DAMA", "prey": "DDPG"},
                    {"delay_s": d, "predators": other, "prey": "DDPG"},
                )
            )
        for other in ("MA", "DA", "DDPG"):
            out.append(
                Claim(
                    T2_BEST,
                    f"{d} s, the DDPG predators: DAMA prey vs {other} prey",
                    "touches_per_episode",
                    {"delay_s": d, "predators": "DDPG", "prey": "DAMA"},
                    {"delay_s": d, "predators": "DDPG", "prey": other},
                    higher_is_better=False,
                )
            )
    # The improvement over the DDPG predators against the same prey is larger for MA than for DA at
    # 0.2 s (and the other way round at 0.6 s): MA's predators score more than DA's, over all prey.
    out.append(
        Claim(
            T2_SHIFT,
            "0.2 s, over all prey",
            "touches_per_episode",
            {"delay_s": 0.2, "predators": "MA"},
            {"delay_s": 0.2, "predators": "DA"},
        )
    )
    out.append(
        Claim(
            T2_SHIFT,
            "0.6 s, over all prey",
            "touches_per_episode",
            {"delay_s": 0.6, "predators": "DA"},
            {"delay_s": 0.6, "predators": "MA"},
        )
    )
    return out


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
            means = [_curve_mean(cells, key, step, task=task, variant=variant) for step in LEARNING_SPEED_STEPS]
            cols = ["–" if m is None else f"{m:.2f}" for m in means]
            final = cells.values(key.removeprefix("eval_"), task=task, variant=variant)
            cols.append(f"{np.mean(final):.2f}" if final else "–")
            lines.append(f"| {task} | {variant} | {len(runs)} | " + " | ".join(cols) + " |")
    return lines


def table2_tables(pairs: Cells) -> list[str]:
    """Per delay: ours (mean [95% CI] over seed pairs) beside the paper's (mean ± std), and the
    paper's improvement columns (touches minus the DDPG predators' against the same prey)."""
    lines = []
    variants = ("DAMA", "MA", "DA", "DDPG")
    for d in (0.2, 0.4, 0.6):
        if not pairs.values("touches_per_episode", delay_s=d):
            continue
        lines += [
            "",
            f"Touches per episode at {d} s (rows: the prey's algorithm; columns: the predators'; "
            "ours: mean [95% CI] over the 3 x 3 seed pairs, each side's runs resampled; paper: mean ± std):",
            "",
            "| prey | "
            + " | ".join(f"{v} predators" for v in variants)
            + " | improvement DAMA / MA / DA (ours) | (paper) |",
            "|---|" + "---|" * (len(variants) + 2),
        ]
        for prey in variants:
            cells, means = [], {}
            for pred in variants:
                ci = pairs.ci("touches_per_episode", delay_s=d, predators=pred, prey=prey)
                paper = PAPER_TABLE2[d][prey][pred]
                if ci:
                    m, lo, hi = ci
                    means[pred] = m
                    cells.append(f"{m:.1f} [{lo:.1f}, {hi:.1f}] / {paper[0]} ± {paper[1]}")
                else:
                    cells.append(f"– / {paper[0]} ± {paper[1]}")
            ours = (
                " / ".join(f"{means[v] - means['DDPG']:.1f}" for v in variants[:3])
                if len(means) == len(variants)
                else "–"
            )
            paper_imp = " / ".join(
                f"{PAPER_TABLE2[d][prey][v][0] - PAPER_TABLE2[d][prey]['DDPG'][0]:.1f}" for v in variants[:3]
            )
            lines.append(f"| {prey} | " + " | ".join(cells) + f" | {ours} | {paper_imp} |")
    return lines


def _ranks(x: list[float]) -> np.ndarray:
    """Ranks 1..n, ties at their average rank."""
    x = np.asarray(x, float)
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(1, len(x) + 1)
    for v in np.unique(x):
        ranks[x == v] = ranks[x == v].mean()
    return ranks


def table2_findings(pairs: Cells) -> list[str]:
    """Table II in words, per complete delay: whose predators touch most against each prey, and which
    prey holds the DDPG predators lowest (the paper: DAMA's, in every row and at every delay)."""
    variants = ("DAMA", "MA", "DA", "DDPG")
    parts = []
    for d in (0.2, 0.4, 0.6):
        mean = {
            (pred, prey): np.mean(v)
            for pred in variants
            for prey in variants
            if (v := pairs.values("touches_per_episode", delay_s=d, predators=pred, prey=prey))
        }
        if len(mean) < len(variants) ** 2:
            continue
        best: dict[str, list[str]] = {}
        for prey in variants:
            best.setdefault(max(variants, key=lambda pred: mean[(pred, prey)]), []).append(prey)
        tops = "; ".join(
            f"{pred}'s "
            + ("against every prey" if len(prey) == len(variants) else f"against the {', '.join(prey)} prey")
            for pred, prey in best.items()
        )
        hardest = min(variants, key=lambda prey: mean[("DDPG", prey)])
        parts.append(f"at {d} s, {tops}, and the DDPG predators touch least against the {hardest} prey")
    if not parts:
        return []
    return [
        "",
        "**In words** (seed-pair means; the verdicts above say which differences the intervals "
        "support): the predators that touch most against each prey are "
        + "; ".join(parts)
        + ". The paper has DAMA's predators the strongest against every prey and the DAMA prey the "
        "hardest for the DDPG predators, at every delay. Fig. 4's predator-prey (above: predators "
        "trained against a fixed prey) is the closest measurement we have of why centralized critics' "
        "predators trail (the same predators' settings; there the prey is fixed, here it learns too).",
    ]


def table2_scale(pairs: Cells) -> list[str]:
    """Ours against the paper's Table II cell by cell, per delay with all 16 cells: the ratio of the
    paper's number to ours (the scale) and the rank correlation over the cells (the pattern)."""
    variants = ("DAMA", "MA", "DA", "DDPG")
    rows = []
    for d in (0.2, 0.4, 0.6):
        ours, paper = [], []
        for prey in variants:
            for pred in variants:
                v = pairs.values("touches_per_episode", delay_s=d, predators=pred, prey=prey)
                if v:
                    ours.append(float(np.mean(v)))
                    paper.append(PAPER_TABLE2[d][prey][pred][0])
        if len(ours) < len(variants) ** 2:
            continue
        ratio = np.array(paper) / np.maximum(np.array(ours), 1e-9)
        rho = float(np.corrcoef(_ranks(ours), _ranks(paper))[0, 1])
        rows.append(
            f"| {d} | {min(ours):.2f} to {max(ours):.2f} | {min(paper):.1f} to {max(paper):.1f} | "
            f"{np.median(ratio):.1f} ({ratio.min():.1f} to {ratio.max():.1f}) | {rho:.2f} |"
        )
    if not rows:
        return []
    return [
        "",
        "Ours against the paper's numbers, over the 16 cells of each delay: the scale (the paper's "
        "number divided by ours, median and range) and the pattern (Spearman rank correlation of the "
        "16 cells; 1: the same order). In MPE's predator-prey every predator is rewarded +10 for each "
        "touch by any predator, so one predator's episode return is 10 x the touches: a ratio near 10 "
        "is what the paper's table shows if its numbers are a predator's return rather than touches "
        "(the paper does not define its count; the authors' scenario file is not published).",
        "",
        "| delay_s | ours (touches per episode) | paper | paper / ours: median (range) | rank correlation |",
        "|---|---|---|---|---|",
    ] + rows


DM_RANDOM, DM_K2, DM_CONS, DM_OBS, DM_MA = (
    "DAMA random k in [0, 4]",
    "DAMA k=2",
    "DAMA conservative [0, 4]",
    "DAMA random k in [0, 4], observe_delay",
    "MA k=2",
)
DM_ROBUST = "training under random delays buys robustness to test delays other than the training delay"
DM_COST = "the price: at the constant delay it was trained for, the constant run is better"
DM_CONS_Q = "the conservative buffer makes per-step jitter harmless (it runs k=4 whatever is drawn)"
DM_OBS_Q = "observe_delay helps where the delay varies by episode (the state is Markov again)"
DM_AWARE = "delay awareness pays at the training delay (Fig. 4's claim, at k=2)"


def delay_model_claims() -> list[Claim]:
    """Our hypotheses for the delay-models campaign (not the paper's)."""

    def cell(training, test):
        return {"training delay": training, "test delay": test}

    out = [
        Claim(DM_ROBUST, f"test delay {d}", "team_return", cell(DM_RANDOM, d), cell(DM_K2, d))
        for d in ("0", "4", "episode:0-4", "random:0-4")
    ]
    out.append(Claim(DM_COST, "test delay 2", "team_return", cell(DM_K2, "2"), cell(DM_RANDOM, "2")))
    out.append(
        Claim(DM_CONS_Q, "test delay random:0-4", "team_return", cell(DM_CONS, "random:0-4"), cell(DM_K2, "random:0-4"))
    )
    out += [
        Claim(DM_OBS_Q, f"test delay {d}", "team_return", cell(DM_OBS, d), cell(DM_RANDOM, d))
        for d in ("episode:0-4", "random:0-4")
    ]
    out.append(Claim(DM_AWARE, "test delay 2", "team_return", cell(DM_K2, "2"), cell(DM_MA, "2")))
    return out


def delay_model_table(tested: Cells) -> list[str]:
    """Training delay x test delay: the greedy team return, mean [95% CI] over the seeds."""
    tests = list(dict.fromkeys(r["trial"]["labels"]["test delay"] for r in tested.records))
    if not tests:
        return []
    trained = list(dict.fromkeys(r["trial"]["labels"]["training delay"] for r in tested.records))
    lines = [
        "",
        f"Greedy team return under each test delay (rows: how the run was trained; mean [95% CI] over "
        f"the seeds, each seed's value its mean over {FINAL_EVAL_EPISODES} episodes from seed "
        f"{FINAL_EVAL_SEED}; 'episode:0-4' is a per-episode random delay, 'random:0-4' per step):",
        "",
        "| training delay | " + " | ".join(tests) + " |",
        "|---|" + "---|" * len(tests),
    ]
    for label in trained:
        row = []
        for d in tests:
            v = tested.values("team_return", **{"training delay": label, "test delay": d})
            row.append(_fmt(bootstrap_ci(v), len(v)) if v else "–")
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return lines


CLAIMS: dict[str, Callable[[], list[Claim]]] = {
    "fig4": fig4_claims,
    "fig5": fig5_claims,
    "intersection": intersection_claims,
    "table2": table2_claims,
    "delay-models": delay_model_claims,
}
GROUPS = {
    "fig4": (["task", "variant"], ["team_return", "predator_return", "touches_per_episode"]),
    "fig5": (["task", "dt", "k", "variant"], ["team_return"]),
    "table2": (["delay_s", "variant"], ["touches_per_episode", "team_return"]),
    "intersection": (["algorithm", "delay_s", "variant"], ["success_rate", "crash_rate", "stuck_rate"]),
    "delay-models": (["training delay"], ["team_return"]),
}
TITLES = {
    "fig4": "Fig. 4: the effect of delay awareness (k=1)",
    "fig5": "Fig. 5: delay sensitivity, DAMA vs MA",
    "table2": "Table II: predator-prey cross-play",
    "intersection": "The unsignalized intersection",
    "delay-models": "Beyond the paper: training under random delays, tested under others",
}


# -- plots ------------------------------------------------------------------------------------------
def _plot_fig4(cells: Cells, out: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted(
        {r["trial"]["labels"]["task"] for r in cells.records if "k" in r["trial"]["labels"]}
    )  # not the prey source
    if not tasks:
        return None
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.4), squeeze=False)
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
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_fig5(cells: Cells, out: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(task, dt) for task in ("communication", "navigation") for dt in (0.1, 0.2)]
    panels = [p for p in panels if cells.values("team_return", task=p[0], dt=p[1])]
    if not panels:
        return None
    fig, axes = plt.subplots(2, len(panels), figsize=(4.2 * len(panels), 6.2), squeeze=False)
    for col, (task, dt) in enumerate(panels):
        ax, gap_ax = axes[0][col], axes[1][col]
        means = {}
        for variant in ("DAMA", "MA"):
            ks, m, lo, hi = [], [], [], []
            for k in (0, *FIG5_KS):
                v = cells.values("team_return", task=task, dt=dt, k=k, **({} if k == 0 else {"variant": variant}))
                if v:
                    c = bootstrap_ci(v)
                    ks.append(k), m.append(c[0]), lo.append(c[1]), hi.append(c[2])
            means[variant] = dict(zip(ks, m))
            ax.plot(ks, m, marker="o", label=variant)
            ax.fill_between(ks, lo, hi, alpha=0.2)
        ax.set_title(f"{task}, dt {dt} s", fontsize=9)
        ax.set_xlabel("action delay k (steps)")
        ax.set_ylabel("greedy team return")
        ax.legend(fontsize=7)
        ks = sorted(set(means["DAMA"]) & set(means["MA"]) - {0})
        gaps = [fig5_gap(cells, task, dt, (k,))[0] for k in ks]
        heights = [means["DAMA"][k] - means["MA"][k] for k in ks]
        gap_ax.bar(ks, heights)
        with_ci = [(k, h, g) for k, h, g in zip(ks, heights, gaps) if g is not None]
        if with_ci:  # the gap's 95% interval, as in the report's gap table
            gap_ax.errorbar(
                [k for k, _, _ in with_ci],
                [h for _, h, _ in with_ci],
                yerr=[[h - g[1] for _, h, g in with_ci], [g[2] - h for _, h, g in with_ci]],
                fmt="none",
                ecolor="k",
                capsize=3,
                lw=1,
            )
        gap_ax.axhline(0, color="k", lw=0.5)
        gap_ax.set_xlabel("action delay k (steps)")
        gap_ax.set_ylabel("DAMA - MA (95% CI)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _plot_delay_models(tested: Cells, out: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tests = list(dict.fromkeys(r["trial"]["labels"]["test delay"] for r in tested.records))
    if not tests:
        return None
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(tests))
    for label in dict.fromkeys(r["trial"]["labels"]["training delay"] for r in tested.records):
        cis = [
            bootstrap_ci(v) if v else (np.nan,) * 3
            for v in (tested.values("team_return", **{"training delay": label, "test delay": d}) for d in tests)
        ]
        ax.plot(x, [c[0] for c in cis], marker="o", label=label)
        ax.fill_between(x, [c[1] for c in cis], [c[2] for c in cis], alpha=0.15)
    ax.set_xticks(x, tests, rotation=30)
    ax.set_xlabel("test action delay (steps)")
    ax.set_ylabel("greedy team return")
    ax.set_title("cooperative navigation, dt 0.2 s", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


PLOTS = {"fig4": _plot_fig4, "fig5": _plot_fig5}


def code_line(records: list[dict]) -> str:
    """The commits the trials ran at, with how many each (first seen first); a trial run from a
    checkout with uncommitted changes to the package is marked; and how many continued from a
    resume point (the same numbers as a run that never stopped)."""
    counts: dict[str, int] = {}
    for r in records:
        git = r.get("git") or {}
        name = f"`{(git.get('commit') or 'unknown')[:7]}`" + (" with uncommitted changes" if git.get("dirty") else "")
        counts[name] = counts.get(name, 0) + 1
    line = ", ".join(f"{name} ({n} trial{'s' if n != 1 else ''})" for name, n in counts.items())
    resumed = sum(bool(r.get("resumed")) for r in records)
    return line + (
        f"; {resumed} trial{'s' if resumed != 1 else ''} continued from resume points, bit for bit" if resumed else ""
    )


# -- the page ---------------------------------------------------------------------------------------
def report(root: Path = ROOT, out: Path | None = None) -> Path:
    """Writes ``docs/reproduction.md`` (and its plots under ``docs/img/reproduction/``)."""
    out = out or root / "docs" / "reproduction.md"
    img_dir = root / "docs" / "img" / "reproduction"
    lines = [
        "# Reproducing the paper",
        "",
        "Generated by `damarl campaign report` from the result files under `docs/data/reproduction/` "
        "(one per finished trial: config, seed, learning curve, final greedy evaluation, wall time, git "
        "commit); do not edit by hand. `damarl campaign status NAME` lists what is still running or pending.",
        "",
        "**Verdict rule.** " + VERDICT_RULE,
        "",
        f"**Settings** (the YAML headers in `rllib_damarl/tuned_examples/` hold the rest): "
        "the paper preset of the authors' "
        "code (gamma 0.95, 2x64 actor and critic, Adam lr 0.01, tau 0.01, batch 1024, one update of every "
        "policy per 100 env steps, Gaussian exploration annealed to 0 over the run); 25,000 episodes of 25 "
        "steps (625k env steps; Table II 30,000; the intersection: its YAML's 150k env steps); every trial's "
        "final policy evaluated greedily on "
        f"{FINAL_EVAL_EPISODES} episodes seeded {FINAL_EVAL_SEED}, {FINAL_EVAL_SEED}+1, ... (the same for all "
        "trials); explicit seeds 0..S-1.",
        "",
        "| campaign | trials defined | finished |",
        "|---|---|---|",
    ]
    sections = []
    for campaign in CAMPAIGNS:
        records = load_results(campaign, root)
        lines.append(f"| {campaign} | {len(trials(campaign))} | {len(records)} |")
        cells = Cells(records)
        sec = ["", f"## {TITLES[campaign]}", ""]
        if not records:
            sec.append(f"No finished trials yet (`damarl campaign run {campaign}`).")
            sections += sec
            continue
        wall = [r["wall_s"] for r in records]
        sec.append(
            f"{len(records)} of {len(trials(campaign))} trials finished; wall time per trial "
            f"{np.mean(wall) / 60:.0f} min on average (min {min(wall) / 60:.0f}, max {max(wall) / 60:.0f})."
        )
        sec.append(f"Code: {code_line(records)} (`docs/results.md` says what changed between commits).")
        if campaign == "intersection":
            sec += ["", INT_SETTINGS]
        claims = CLAIMS[campaign]()
        claim_cells = cells
        if campaign == "table2":
            from reproduction.crossplay import pair_records

            claim_cells = Cells(pair_records(root))
            if not claim_cells.records:
                sec += [
                    "",
                    "The cross-play runs once all 12 trials of a delay have finished (`damarl campaign run table2`).",
                ]
        if campaign == "delay-models":
            from reproduction.delay_tests import delay_test_records

            claim_cells = Cells(delay_test_records(root))
            sec += [
                "",
                "Not a claim of the paper: what the delay models of this plugin are for (see "
                "`rllib_damarl/tuned_examples/delay_models.yaml`: 200k env steps per run, a third of the paper's "
                "budget). The claims below are our hypotheses, judged by the same rule.",
            ]
        if claims and claim_cells.records:
            title = "Our hypotheses" if campaign == "delay-models" else "What the paper claims"
            sec += ["", f"### {title}, and what we measure", ""] + verdict_summary(claim_cells, claims) + [""]
            if campaign == "fig4":
                sec += predator_prey_findings(cells, root)
            sec += claims_table(claim_cells, claims, "hypothesis" if campaign == "delay-models" else "paper's claim")
        if campaign == "fig4" and cells.values("touches_per_episode", task="predator-prey"):
            sec += [
                "",
                "### Predator-prey: how fast each variant's predators learn",
                "",
                "Greedy touches per episode of the predators against the fixed prey along training "
                "(the mean over seeds of each run's last evaluation at or before that many env steps; "
                "the YAML's evaluation episodes), and each run's final evaluation "
                f"({FINAL_EVAL_EPISODES} episodes).",
                "",
            ] + learning_speed_table(cells, ["predator-prey", PREDATOR_TABLE_TASK, *FIG4_ABLATIONS])
        for task, (title, what, _, _) in FIG4_ABLATIONS.items():
            if campaign == "fig4" and cells.values("predator_return", task=task):
                sec += [
                    "",
                    f"### Why the centralized predators trail: {title} (an ablation)",
                    "",
                    "Not a claim of the paper: a test of why both centralized variants trail the decentralized "
                    f"ones on predator-prey. {what}",
                    "",
                ] + claims_table(cells, fig4_ablation_claims(task), "hypothesis (ours)")
        if campaign == "fig5":
            sec += fig5_gap_table(cells) + fig5_swing_table(cells) + fig5_short_delays(cells)
        if campaign == "table2":
            sec += table2_findings(claim_cells) + table2_tables(claim_cells) + table2_scale(claim_cells)
        if campaign == "delay-models":
            sec += delay_model_table(claim_cells)
            img_dir.mkdir(parents=True, exist_ok=True)
            if _plot_delay_models(claim_cells, img_dir / "delay-models.png") is not None:
                sec += ["", "![delay-models](img/reproduction/delay-models.png)"]
        keys, metrics = GROUPS[campaign]
        sec += ["", "### Every cell (each trial's own final evaluation)", ""] + cells_table(cells, keys, metrics)
        if campaign == "intersection":  # its outcomes split by seed (a run succeeds, or it ends stuck)
            sec += ["", "Per seed (% of the 100 test episodes):", ""] + per_seed_table(cells, keys, metrics)
            failed = intersection_failure_claims()
            sec += ["", INT_FAILED, ""] + claims_table(cells, failed, "hypothesis (ours)")
            sec += ["", failure_counts_line(cells, failed)]
        if campaign in PLOTS:
            img_dir.mkdir(parents=True, exist_ok=True)
            written = PLOTS[campaign](cells, img_dir / f"{campaign}.png")
            if written is not None:
                sec += ["", f"![{campaign}](img/reproduction/{campaign}.png)"]
        sections += sec
    out.write_text("\n".join(lines + sections) + "\n")
    return out
