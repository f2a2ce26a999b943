"""Where a running DAMA-DDPG trial's time goes: samples its process with py-spy (a sampling
profiler that attaches to the running process and does not change it) and sums the main thread's
samples by what they were doing.

    pip install --target /tmp/pyspy py-spy      # outside the project's venv; any py-spy >= 0.3
    .venv/bin/python benchmarks/trial_profile.py --pid PID [--seconds 60] [--py-spy /tmp/pyspy/bin/py-spy]
    .venv/bin/python benchmarks/trial_profile.py --pid PID --save benchmarks/results/trial_profile-NAME.txt.gz
    .venv/bin/python benchmarks/trial_profile.py --raw benchmarks/results/trial_profile-NAME.txt.gz  # again

PID is a trial's training process (`damarl train`, or a campaign trial: `pgrep -f reproduction.training`).
Each main-thread sample goes to the first category, in the order listed, whose function is on its
stack (Ray's helper threads, which wait, are left out). Prints a table of shares.
"""

from __future__ import annotations

import argparse
import gzip
import subprocess
import tempfile
from collections import Counter
from pathlib import Path

# (category, function names, as py-spy prints them, that put a sample in it), the first match wins.
CATEGORIES: list[tuple[str, tuple[str, ...]]] = [
    ("evaluation (greedy episodes)", ("Algorithm.evaluate",)),
    ("update: replay sampling", ("JointReplayBuffer.sample_columns",)),
    ("update: actor and target forwards", ("DAMADDPGTorchRLModule._forward_train",)),
    ("update: losses (critic forwards)", ("DAMADDPGTorchLearner.compute_losses",)),
    ("update: backward", ("DAMADDPGTorchLearner.compute_gradients",)),
    (
        "update: clipping, optimizer steps",
        ("DAMADDPGTorchLearner.postprocess_gradients", "DAMADDPGTorchLearner.apply_gradients"),
    ),
    ("update: target nets, rest", ("DAMADDPGTorchLearner.joint_update",)),
    ("sampling: the env's own step", ("MPEEnv.step", "IntersectionEnv.step")),
    ("sampling: the delayed env wrapper", ("DelayedMultiAgentEnv.step", "DelayedMultiAgentEnv.reset")),
    ("sampling: actor forwards, exploration", ("JointEnvRunner._act",)),
    ("sampling: pending actions (observation)", ("JointEnvRunner._observe",)),
    ("sampling: the rest of the loop", ("JointEnvRunner._sample", "MultiAgentEnvRunner.sample")),
    ("weight sync, metrics, rest of the iteration", ("Algorithm.step",)),
]
OTHER = "outside training iterations"


def classify(stack: list[str]) -> str | None:
    """The category of one sample (its frames, outermost first); None for a helper thread's."""
    if any(f.startswith("Thread._bootstrap") for f in stack):
        return None
    functions = {f.split(" (", 1)[0] for f in stack}
    for name, marks in CATEGORIES:
        if functions.intersection(marks):
            return name
    return OTHER


def summarize(raw: str) -> tuple[Counter, int]:
    """(category -> samples, main-thread samples) of a ``py-spy record -f raw`` text."""
    counts: Counter = Counter()
    for line in raw.splitlines():
        if not line.strip():
            continue
        stack, n = line.rsplit(" ", 1)
        category = classify(stack.split(";"))
        if category is not None:
            counts[category] += int(n)
    return counts, sum(counts.values())


def record(pid: int, seconds: int, py_spy: str) -> str:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "stacks.txt"
        subprocess.run(
            [
                py_spy,
                "record",
                "--pid",
                str(pid),
                "--duration",
                str(seconds),
                "--rate",
                "50",
                "--format",
                "raw",
                "--output",
                str(out),
                "--nonblocking",
            ],
            check=True,
        )
        return out.read_text()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--pid", type=int, help="the trial's training process")
    src.add_argument("--raw", type=Path, help="a saved `py-spy record --format raw` file (.gz: gzipped)")
    parser.add_argument("--save", type=Path, help="write the samples here, gzipped (with --pid)")
    parser.add_argument("--seconds", type=int, default=60)
    parser.add_argument("--py-spy", default="py-spy", help="the py-spy executable")
    args = parser.parse_args()
    if args.raw:
        raw = gzip.decompress(args.raw.read_bytes()).decode() if args.raw.suffix == ".gz" else args.raw.read_text()
    else:
        raw = record(args.pid, args.seconds, args.py_spy)
        if args.save:
            args.save.write_bytes(gzip.compress(raw.encode(), mtime=0))
    counts, total = summarize(raw)
    if not total:
        raise SystemExit("no main-thread samples: is it the trial's training process?")
    print(f"{total} main-thread samples")
    print("| what | share of the main thread |\n|---|---|")
    for name in [c for c, _ in CATEGORIES] + [OTHER]:
        if counts[name]:
            print(f"| {name} | {100 * counts[name] / total:.1f}% |")


if __name__ == "__main__":
    main()
