"""Learning runs on the unsignalized intersection (damarl/intersection, the paper's Section V-B):
one trial of ``tuned_examples/intersection.yaml`` at one delay, variant and seed, then the greedy
evaluation of its final checkpoint (the same as ``damarl evaluate``).

    .venv/bin/python reproduction/experiments/intersection_learning.py --variant DAMA --delay-s 0.8 --seed 0

Writes results/intersection_learning/<variant>_<delay>s_s<seed>/step_<N>/ (a checkpoint at every
evaluation) and results/intersection_learning/<variant>_<delay>s_s<seed>.json: success / crash /
stuck rates of the greedy policy every --eval-every env steps (--curve-episodes validation
episodes, seeds 20000+, played from the saved checkpoint as ``damarl evaluate`` does, outside
training's random streams), and over --eval-episodes test episodes (seeds 10000+) for the final
checkpoint and for the one the validation curve selects. ``--set KEY=VALUE`` overrides any key of
the YAML's config, as with ``damarl train``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import ray
import torch

from rllib_damarl.analysis.evaluation import evaluate
from rllib_damarl.integration.local_ray import start_local_ray
from rllib_damarl.tune import experiment_file as ef
from rllib_damarl.tune import tuned_examples

VARIANTS = {"DAMA": True, "MA": False}  # centralized critics in both; aware or not
YAML = tuned_examples.path_of("intersection")
OUTCOMES = ("success", "crash", "stuck")
VALIDATION_SEED, TEST_SEED = 20_000, 10_000  # episode seeds: validation 20000+, test 10000+


def build(variant: str, delay_s: float, seed: int, steps: int, sets: list[str]):
    name, exp = next(iter(ef.load(YAML).items()))
    cfg = exp["config"]
    for key, value in [
        ("action_delay_s", delay_s),
        ("aware", VARIANTS[variant]),
        ("seed", seed),
        ("exploration_anneal_timesteps", steps),
    ] + [ef.parse_assignment(s) for s in sets]:
        ef.set_dotted(cfg, key, value)
    cfg["evaluation_interval"] = None  # validation plays the saved checkpoints instead (main)
    return ef.build_config(name, exp), cfg


def rates(env_runners: dict) -> dict:
    return {k: env_runners.get(f"{k}_rate") for k in OUTCOMES}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", choices=sorted(VARIANTS), default="DAMA")
    p.add_argument("--delay-s", type=float, default=0.8)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=150_000)
    p.add_argument("--eval-every", type=int, default=25_000)
    p.add_argument("--curve-episodes", type=int, default=30)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default="results/intersection_learning")
    args = p.parse_args()

    torch.set_num_threads(1)
    config, cfg = build(args.variant, args.delay_s, args.seed, args.steps, args.set)
    tag = f"{args.variant}_{args.delay_s:g}s_s{args.seed}"
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    start_local_ray(1, log_to_driver=False)
    algo = config.build_algo()
    curve, t0, next_eval, steps = [], time.time(), args.eval_every, 0
    while steps < args.steps:
        result = algo.train()
        steps = int(result["env_runners"]["num_env_steps_sampled_lifetime"])
        if steps >= next_eval or steps >= args.steps:
            checkpoint = algo.save_to_path(str(out / tag / f"step_{steps}"))
            with torch.random.fork_rng(devices=[]):  # validation leaves training's random streams alone
                ev = evaluate(checkpoint, episodes=args.curve_episodes, seed=VALIDATION_SEED)
            curve.append(
                {
                    "env_steps": steps,
                    **{k: ev[f"{k}_rate"]["mean"] for k in OUTCOMES},
                    "train": rates(result["env_runners"]),
                    "wall_s": round(time.time() - t0, 1),
                    "checkpoint": checkpoint,
                }
            )
            print(json.dumps(curve[-1]), flush=True)
            next_eval += args.eval_every
    train_s = round(time.time() - t0, 1)
    algo.stop()
    ray.shutdown()
    # Checkpoint selection on the curve's validation episodes (most successes, then fewest crashes,
    # then the later one); both the final and the selected checkpoint are then tested on
    # --eval-episodes fresh seeded episodes.
    best = max(curve, key=lambda c: (c["success"], -c["crash"], c["env_steps"]))
    tested = {}
    for name, point in (("final", curve[-1]), ("selected", best)):
        result = evaluate(point["checkpoint"], episodes=args.eval_episodes, seed=TEST_SEED)
        tested[name] = {
            "env_steps": point["env_steps"],
            "checkpoint": point["checkpoint"],
            **{k: result[f"{k}_rate"]["mean"] for k in OUTCOMES},
        }
    record = {
        "variant": args.variant,
        "delay_s": args.delay_s,
        "seed": args.seed,
        "steps": steps,
        "overrides": args.set,
        "config": {k: v for k, v in cfg.items() if k not in ("evaluation_config",)},
        **tested,
        "test_episodes": args.eval_episodes,
        "train_wall_s": train_s,
        "curve": curve,
    }
    (out / f"{tag}.json").write_text(json.dumps(record, indent=1))
    print(
        json.dumps({"tag": tag, "final": tested["final"], "selected": tested["selected"], "train_wall_s": train_s}),
        flush=True,
    )


if __name__ == "__main__":
    main()
