"""Fig. 4's predator-prey, measured by ``experiments/predator_gradient_noise.py`` (its JSON under
``docs/data/``): the predators' actor-gradient noise and critic fit per variant along training, and by
the verdict rule whether each decentralized variant's is better than its centralized twin's."""

from __future__ import annotations

import json
from pathlib import Path

from reproduction.report.cells import MIN_SEEDS
from reproduction.report.comparisons import Family, compare
from reproduction.report.tables import fmt
from reproduction.trials import VARIANTS
from rllib_damarl.analysis.stats import t_interval

GRADIENT_NOISE = Path("docs") / "data" / "predator_gradient_noise.json"
LYU_2021 = (
    'Lyu et al. ("Contrasting Centralized and Decentralized Critics in Multi-Agent Reinforcement '
    'Learning", AAMAS 2021) find in general that a centralized critic is not strictly better than a '
    "decentralized one and can raise the variance of the policy gradient"
)


def findings(root: Path, family: Family) -> list[str]:
    """``experiments/predator_gradient_noise.py``'s results (empty if none): per variant and point, the
    seed mean [95% t interval] of the predators' actor-gradient SNR (and its norm at the last point), and by
    the verdict rule whether each decentralized variant's SNR is above that of the centralized one
    that differs from it in the critic only."""
    path = root / GRADIENT_NOISE
    runs = json.loads(path.read_text())["runs"] if path.is_file() else []
    if not runs:
        return []
    at = runs[0]["at"]
    values, rows = _per_variant(runs, at, ("snr",), ("grad_norm", 1000))
    lines = [
        "| variant | seeds | " + " | ".join(f"SNR at {a // 1000}k" for a in at) + " | gradient norm at "
        f"{at[-1] // 1000}k (x 1e-3) |",
        "|---" * (len(at) + 3) + "|",
    ] + rows
    verdicts = _twin_verdicts(values["snr"], at, family, "snr")
    fit = critic_fit(runs, at, family)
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
    """Per variant with runs that measured ``keys`` at the points ``at``: key -> variant -> the seeds'
    values at each point, and a table row per variant with their mean [95% t interval] (key by key) and,
    with ``last`` = (key, scale), that key at the last point x scale."""
    values: dict[str, dict[str, list]] = {key: {} for key in keys}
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
            values[key][variant] = [[r["points"][i][key] for r in mine] for i in range(len(at))]
            cells += [fmt(t_interval(v) if len(v) >= MIN_SEEDS else None, len(v)) for v in values[key][variant]]
        if last is not None:
            v = [r["points"][-1][last[0]] for r in mine]
            cells.append(fmt(t_interval(v) if len(v) >= MIN_SEEDS else None, len(v), last[1]))
        rows.append(f"| {variant} | {len(mine)} | " + " | ".join(cells) + " |")
    return values, rows


TWINS = (
    ("DA", "DAMA"),
    ("DDPG", "MA"),
)  # each decentralized variant and the centralized one it differs from in the critic only


def _twin_verdicts(
    values: dict[str, list], at: list[int], family: Family, key: str, higher_is_better: bool = True
) -> dict[str, list[str]]:
    """Per twin pair present, "decentralized from centralized" -> the verdict of "decentralized better" at each
    point (each a comparison of the section's family)."""
    op = ">" if higher_is_better else "<"
    return {
        f"{d} from {c}": [
            family.verdict(
                Family.key("gradient noise", key, {"variant": d, "point": i}, {"variant": c, "point": i}),
                compare(x, y),
                higher_is_better,
                said=f"predators' {key} at {a // 1000}k env steps: {d} {op} {c}",
            )
            for i, (a, x, y) in enumerate(zip(at, values[d], values[c]))
        ]
        for d, c in TWINS
        if d in values and c in values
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


def critic_fit(runs: list[dict], at: list[int], family: Family) -> list[str]:
    """The same experiment's critic fit (empty for runs recorded without it): per variant and point, the
    seed mean [95% t interval] of the fraction of the TD targets' variance the predators' critic leaves
    unexplained on held-out greedy episodes and on its replay, and by the verdict rule whether each
    decentralized variant's critic fits better than its centralized twin's, on each."""
    keys = ("heldout_unexplained", "train_unexplained")
    values, rows = _per_variant(runs, at, keys)
    if not rows:
        return []
    lines = [
        "| variant | seeds | "
        + " | ".join(f"{where} unexplained at {a // 1000}k" for where in ("held-out", "replay") for a in at)
        + " |",
        "|---" * (2 * len(at) + 2) + "|",
    ] + rows
    heldout, replay = (_twin_verdicts(values[key], at, family, key, higher_is_better=False) for key in keys)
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
