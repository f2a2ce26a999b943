"""Beyond the paper, the ``dama-ppo`` campaign (issue 34): the pilot that chose the budget, our
hypotheses about DAMA-PPO's variants, and DAMA-PPO against DAMA-DDPG's Fig. 5 runs of the same cells
at equal env steps, at equal wall time and at each one's budget; and the learning curves' plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reproduction.records import experiment_of
from reproduction.report.aggregate_view import View
from reproduction.report.cells import MIN_SEEDS, Cells, load_results
from reproduction.report.plots import save
from reproduction.report.section import Measured, Section
from reproduction.report.verdicts import Claim
from reproduction.trials import FINAL_EVAL_EPISODES, PPO_KS, PPO_PILOT, PPO_PILOT_STEPS, trials
from rllib_damarl.analysis.plotting import pyplot
from rllib_damarl.analysis.stats import t_interval

DT = 0.2
AWARE = "delay awareness pays for PPO as for DDPG (DAMA-PPO > MA-PPO)"
CENTRAL = "centralized training pays for delay-aware PPO (DAMA-PPO > DA-PPO)"
VS_DDPG = "DAMA-PPO against DAMA-DDPG (Fig. 5's runs of the same cell)"
STEPS, WALL, BUDGETS = "equal env steps", "equal wall time", "each one's budget"
MEASURES = (STEPS, WALL, BUDGETS)


def budget() -> int:
    """The campaign's budget in env steps: the tuned example's stop (what the pilot chose)."""
    campaign = next(t for t in trials("dama-ppo") if t.labels["run"] == "campaign")
    return int(experiment_of(campaign)["stop"]["num_env_steps_sampled_lifetime"])


def claims() -> list[Claim]:
    """Our hypotheses for the dama-ppo campaign (issue 34's questions; not the paper's)."""
    out = []
    for quote, other in ((AWARE, "MA-PPO"), (CENTRAL, "DA-PPO")):
        for k in PPO_KS:
            cell = {"run": "campaign", "k": k}
            a, b = {**cell, "variant": "DAMA-PPO"}, {**cell, "variant": other}
            out.append(Claim(quote, f"k={k}", "team_return", a, b))
    for measure in MEASURES:
        for k in PPO_KS:
            cell = {"measure": measure, "k": k}
            out.append(
                Claim(
                    VS_DDPG,
                    f"k={k}, {measure}",
                    "team_return",
                    {**cell, "algorithm": "DAMA-PPO"},
                    {**cell, "algorithm": "DAMA-DDPG"},
                )
            )
    return out


def _evaluations(record: dict) -> list[dict]:
    return [p for p in record.get("curve", []) if p.get("eval_return") is not None]


def _last_before(record: dict, key: str, limit: float) -> dict | None:
    """The run's last greedy evaluation during training at or before ``limit`` of ``key`` (env_steps, wall_s)."""
    before = [p for p in _evaluations(record) if p[key] <= limit]
    return before[-1] if before else None


def _ddpg_runs(fig5: list[dict], k: int) -> list[dict]:
    """DAMA-DDPG's runs of the cell (navigation, dt 0.2 s, delay-aware, k) among Fig. 5's results."""
    return [r for r in fig5 if r["trial"]["labels"] == {"task": "navigation", "dt": DT, "variant": "DAMA", "k": k}]


def _ppo_runs(cells: Cells, k: int, variant: str = "DAMA-PPO") -> list[dict]:
    return [
        r
        for r in cells.records
        if r["trial"]["labels"].get("run") == "campaign"
        and r["trial"]["labels"]["k"] == k
        and r["trial"]["labels"]["variant"] == variant
    ]


def _row(algorithm: str, measure: str, k: int, source: dict, value: float, at: dict) -> dict:
    """A compared value as a record of the judged cells (``at``: where on the run it was read)."""
    return {
        "trial": {"name": source["trial"]["name"], "labels": {"measure": measure, "k": k, "algorithm": algorithm}},
        "seed": source["seed"],
        "final_eval": {"team_return": {"mean": value}},
        "at": at,
    }


def limits(cells: Cells, fig5: list[dict], k: int) -> tuple[int, float] | None:
    """(env steps, wall seconds) the two algorithms are compared at for delay k: DAMA-DDPG's budget (the
    largest env steps its runs have; DAMA-PPO's is larger) and the median wall time of its runs (its
    training, the same clock as the curves'); None while either side has no run. ``fig5``: Fig. 5's results."""
    ddpg, ppo = _ddpg_runs(fig5, k), _ppo_runs(cells, k)
    if not ddpg or not ppo:
        return None
    return min(r["env_steps"] for r in ddpg), float(np.median([r["curve"][-1]["wall_s"] for r in ddpg]))


def judged(cells: Cells, root: Path) -> Cells:
    """What the claims judge: the campaign's trials (not the pilot), and per delay k DAMA-PPO's and
    DAMA-DDPG's greedy returns at equal env steps and at equal wall time (each run's last greedy
    evaluation during training at or before the limits of :func:`limits`: the YAMLs' evaluation
    episodes), and at each one's budget (each run's final evaluation)."""
    records = [r for r in cells.records if r["trial"]["labels"].get("run") == "campaign"]
    fig5 = load_results("fig5", root)
    for k in PPO_KS:
        limit = limits(cells, fig5, k)
        if limit is None:
            continue
        steps, wall = limit
        for algorithm, runs in (("DAMA-PPO", _ppo_runs(cells, k)), ("DAMA-DDPG", _ddpg_runs(fig5, k))):
            for r in runs:
                points = {STEPS: _last_before(r, "env_steps", steps), WALL: _last_before(r, "wall_s", wall)}
                for measure, point in points.items():
                    if point is not None:
                        records.append(_row(algorithm, measure, k, r, point["eval_return"], point))
                final = r["final_eval"]["team_return"]["mean"]
                records.append(_row(algorithm, BUDGETS, k, r, final, {"env_steps": r["env_steps"]}))
    return Cells(records, cells.families)


def _pilot(cells: Cells) -> dict | None:
    return next((r for r in cells.records if r["trial"]["name"] == PPO_PILOT), None)


def pilot_lines(m: Measured) -> list[str]:
    """The pilot: its greedy curve, and what it says about the campaign's budget."""
    pilot, b = _pilot(m.cells), budget()
    lines = [
        "",
        "### The pilot: the budget",
        "",
        f"DAMA-PPO at k=4 (seed 0) for {PPO_PILOT_STEPS / 1e6:g}M env steps (the issue's upper bound), with the "
        "tuned example's settings; the campaign's budget is the tuned example's stop, "
        f"**{b / 1e6:g}M env steps**.",
    ]
    if pilot is None:
        return lines + ["", "The pilot has not finished yet."]
    evals = _evaluations(pilot)
    at_budget = _last_before(pilot, "env_steps", b)
    after = [p["eval_return"] for p in evals if p["env_steps"] > b]
    best = max(evals, key=lambda p: p["eval_return"])
    episodes = pilot["experiment"]["config"]["evaluation_duration"]
    lines[-1] += (
        f" Its greedy team return (each point {episodes} evaluation episodes during training): "
        f"{at_budget['eval_return']:.2f} at {at_budget['env_steps']:,} env steps"
        + (
            f"; after that {len(after)} evaluations up to {evals[-1]['env_steps']:,}, mean {np.mean(after):.2f} "
            f"(min {min(after):.2f}, max {max(after):.2f}), so {b / 1e6:g}M to {PPO_PILOT_STEPS / 1e6:g}M adds "
            f"{np.mean(after) - at_budget['eval_return']:+.2f} on average"
            if after
            else ""
        )
        + f"; its best {best['eval_return']:.2f} at {best['env_steps']:,}; its final evaluation "
        f"({FINAL_EVAL_EPISODES} episodes) {pilot['final_eval']['team_return']['mean']:.2f}. "
        f"Training took {pilot['curve'][-1]['wall_s'] / 60:.0f} min."
    )
    every = range(250_000, PPO_PILOT_STEPS + 1, 250_000)
    marks = list({id(p): p for p in (_last_before(pilot, "env_steps", s) for s in every) if p}.values())
    lines += [
        "",
        "| env steps | " + " | ".join(f"{p['env_steps'] / 1e6:.2f}M" for p in marks) + " |",
        "|---|" + "---|" * len(marks),
        "| greedy team return | " + " | ".join(f"{p['eval_return']:.2f}" for p in marks) + " |",
    ]
    return lines


def comparison_lines(m: Measured) -> list[str]:
    """Where DAMA-PPO and DAMA-DDPG are compared: the limits per k, and the wall times."""
    lines, fig5 = [], load_results("fig5", m.root)
    for k in PPO_KS:
        limit = limits(m.cells, fig5, k)
        if limit is None:
            continue
        steps, wall = limit
        ppo, ddpg = _ppo_runs(m.cells, k), _ddpg_runs(fig5, k)
        ppo_wall = np.median([r["curve"][-1]["wall_s"] for r in ppo])
        lines.append(
            f"- k={k}: equal env steps: each run's last evaluation at or before {steps:,} env steps (DAMA-DDPG's "
            f"budget); equal wall time: at or before {wall:.0f} s of training (the median of DAMA-DDPG's "
            f"{_runs(len(ddpg))}; DAMA-PPO's {_runs(len(ppo))} took {'a median ' if len(ppo) > 1 else ''}"
            f"{ppo_wall:.0f} s to {budget():,} env steps)."
        )
    if not lines:
        return []
    return [
        "",
        "### DAMA-PPO against DAMA-DDPG",
        "",
        "DAMA-DDPG's numbers are Fig. 5's runs of the same cell (navigation, dt 0.2 s, delay-aware, same k; the "
        "paper preset, 625k env steps, the serial loop). Wall times are those of the 2-CPU machines the trials ran "
        "on (each result file's `machine`; their speed differed between sessions, `docs/dama_ppo.md`), beside "
        "whatever else ran (the campaigns ran one or two trials at a time): they compare the algorithms as run "
        "here, not their floors.",
        "",
        *lines,
    ]


def _plot(m: Measured, out: Path) -> Path | None:
    """Left: the pilot's greedy curve and the budget. Then per k: each variant's greedy curve (seed mean
    and 95% t interval per evaluation) and DAMA-DDPG's, against env steps and against wall time."""
    pilot = _pilot(m.cells)
    if pilot is None:
        return None
    ks, fig5 = [k for k in PPO_KS if _ppo_runs(m.cells, k)], load_results("fig5", m.root)
    fig, axes = pyplot().subplots(1, 1 + 2 * len(ks), figsize=(4.2 * (1 + 2 * len(ks)), 3.6), squeeze=False)
    ax = axes[0][0]
    evals = _evaluations(pilot)
    ax.plot([p["env_steps"] for p in evals], [p["eval_return"] for p in evals], marker=".")
    ax.axvline(budget(), color="k", lw=0.8, ls="--", label="budget")
    ax.set_title("pilot: DAMA-PPO, k=4, seed 0", fontsize=9)
    ax.set_xlabel("env steps")
    ax.set_ylabel("greedy team return")
    ax.legend(fontsize=7)
    for i, k in enumerate(ks):
        groups = {v: _ppo_runs(m.cells, k, v) for v in ("DAMA-PPO", "MA-PPO", "DA-PPO")}
        groups["DAMA-DDPG"] = _ddpg_runs(fig5, k)
        for col, key, label in ((1 + 2 * i, "env_steps", "env steps"), (2 + 2 * i, "wall_s", "wall time (s)")):
            ax = axes[0][col]
            for name, runs in groups.items():
                curve = _mean_curve(runs, key)
                if curve:
                    x, mean, lo, hi = curve
                    ax.plot(x, mean, label=name)
                    ax.fill_between(x, lo, hi, alpha=0.2)
            ax.set_title(f"navigation, dt {DT} s, k={k}", fontsize=9)
            ax.set_xlabel(label)
            ax.set_ylabel("greedy team return")
            ax.legend(fontsize=7)
    return save(fig, out)


def _mean_curve(runs: list[dict], key: str) -> tuple | None:
    """Per evaluation index (the runs evaluate at the same env steps): the mean of ``key`` and the seed mean
    with its 95% t interval; None below :data:`MIN_SEEDS` runs."""
    if len(runs) < MIN_SEEDS:
        return None
    evals = [_evaluations(r) for r in runs]
    n = min(len(e) for e in evals)
    x, mean, lo, hi = [], [], [], []
    for j in range(n):
        c = t_interval([e[j]["eval_return"] for e in evals])
        x.append(float(np.mean([e[j][key] for e in evals])))
        mean.append(c[0]), lo.append(c[1]), hi.append(c[2])
    return x, mean, lo, hi


SECTION = Section(
    title="DAMA-PPO (issue 34, not in the paper): delay-aware MAPPO on navigation, dt 0.2 s",
    claims=claims,
    groups=(["run", "k", "variant"], ["team_return"]),
    judged=judged,
    claims_title="Our hypotheses",
    whose="our hypothesis",
    intro=pilot_lines,
    analysis=comparison_lines,
    after_cells=lambda m: m.canvas.plotted("dama_ppo", lambda out: _plot(m, out)),
    views=(
        View(
            "DAMA-PPO, navigation k=1 and k=4",
            "team_return",
            ("run", "k"),
            "variant",
            (("DAMA-PPO", "MA-PPO"), ("DAMA-PPO", "DA-PPO")),
            where=lambda task: task["run"] == "campaign",  # not the pilot
        ),
    ),
)


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"
