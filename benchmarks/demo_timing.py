"""The demo (``make demo``) today against the demo of an older commit, each run alone, alternated:
new, old, new, old (``--rounds 2``), and the medians.

Both run ``python -m rllib_damarl.demo`` with its defaults (what a two-core user gets), the old one
from a temporary ``git worktree`` of ``--old`` (its code imported from there; the same interpreter and
packages). Recorded per run: the demo's own wall time (training and evaluations, from its summary),
the process's wall time (Ray's start and the shutdown included), and the greedy team return of the
first and the last evaluation. Nothing else should run on the machine meanwhile. Writes
``benchmarks/results/demo_timing.json`` and prints the verdict (the median time ratio new / old, and
whether the new demo's final greedy return is at least the old one's).

    .venv/bin/python benchmarks/demo_timing.py --old 92eac12 [--rounds 2] [--env-steps 150000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "demo_timing.json"


def git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def run_demo(checkout: Path, out: Path, env_steps: int) -> dict:
    """One demo run from ``checkout``; its summary plus the process's wall time."""
    t0 = time.time()
    subprocess.run(
        [sys.executable, "-m", "rllib_damarl.demo", "--env-steps", str(env_steps), "--out", str(out)],
        cwd=checkout,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    summary = json.loads((out / "summary.json").read_text())
    return {
        "demo_wall_s": summary["wall_s"],
        "process_wall_s": round(time.time() - t0, 1),
        "first_eval_return": summary["first_eval_return"],
        "final_eval_return": summary["final_eval_return"],
        "sampling": summary.get("sampling", "serial: sample, then update"),  # older demos did not say
    }


def medians(runs: list[dict]) -> dict:
    keys = ("demo_wall_s", "process_wall_s", "final_eval_return")
    return {k: round(statistics.median(r[k] for r in runs), 2) for k in keys}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="the commit to compare with")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--env-steps", type=int, default=150_000)
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.env_steps < 1:
        parser.error("--rounds and --env-steps must be at least 1")
    old = git("rev-parse", "--short", args.old)
    new = git("rev-parse", "--short", "HEAD") + (
        "+changes" if git("status", "--porcelain", "--untracked-files=no") else ""
    )
    runs: dict[str, list[dict]] = {"new": [], "old": []}
    with tempfile.TemporaryDirectory() as tmp:
        worktree = Path(tmp) / "old"
        git("worktree", "add", "--detach", str(worktree), old)
        try:
            for i in range(args.rounds):
                for which, checkout in (("new", ROOT), ("old", worktree)):
                    run = run_demo(checkout, Path(tmp) / f"{which}-{i}", args.env_steps)
                    runs[which].append(run)
                    print(f"{which} ({new if which == 'new' else old}) run {i + 1}: {run}", flush=True)
        finally:
            git("worktree", "remove", "--force", str(worktree))
    m_new, m_old = medians(runs["new"]), medians(runs["old"])
    result = {
        "measured": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "commits": {"new": new, "old": old},
        "env_steps": args.env_steps,
        "order": ", ".join(["new", "old"] * args.rounds),
        "runs": runs,
        "medians": {"new": m_new, "old": m_old},
        "time_ratio_new_over_old": {k: round(m_new[k] / m_old[k], 3) for k in ("demo_wall_s", "process_wall_s")},
        "final_return_at_least_old": m_new["final_eval_return"] >= m_old["final_eval_return"],
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: result[k] for k in ("medians", "time_ratio_new_over_old", "final_return_at_least_old")}))
    return result


if __name__ == "__main__":
    main()
