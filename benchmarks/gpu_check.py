"""DAMA-DDPG's learner on a GPU: the update's time, a short training run and checkpoints across devices.

The project never needs a GPU; this checks, wherever one is available, what the CPU suite checks
structurally (``tests/test_dama_ddpg.py::test_the_joint_update_takes_its_device_from_the_learner``):

1. update time: ms per joint update of navigation's 3 policies (B = 1024, the paper preset) on the
   CPU learner and on the GPU learner (``learners(num_gpus_per_learner=1)``), the same batches;
2. the same update on both: one joint update from the same weights and batch on each device, and
   the largest difference of the resulting weights (float rounding differs between devices: not 0,
   but small);
3. a short training run with the GPU learner (``--train-steps`` env steps, the lean path, one
   local env runner) and its greedy return;
4. checkpoints across devices: saved from the GPU learner, restored into a CPU learner (and back),
   with weights, optimizer moments and noise streams equal.

    python benchmarks/gpu_check.py                      # needs torch with CUDA and a visible GPU
    python benchmarks/gpu_check.py --device cpu         # the same script on CPU only (a dry run)

Writes ``benchmarks/results/gpu_check.json`` (device name, torch version, every number above).
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ["agent_0", "agent_1", "agent_2"]


def config(gpus: float, seed: int = 0):
    from rllib_damarl import with_delays
    from rllib_damarl.algorithms.dama_ddpg import DAMADDPGConfig

    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies=AGENTS, policy_mapping_fn=lambda aid, *a, **kw: aid)
        .env_runners(num_env_runners=0, num_envs_per_env_runner=8, rollout_fragment_length=25)
        .learners(num_learners=0, num_gpus_per_learner=gpus)
        .evaluation(evaluation_config={"explore": False})
        .debugging(seed=seed)
    )
    return with_delays(cfg, action_delay=1)


def learner_state(algo) -> dict:
    """Weights, optimizer moments and noise streams as numpy arrays."""
    from ray.rllib.utils.numpy import convert_to_numpy

    learner = algo.learner_group._learner
    state = learner.get_state(components=["rl_module", "optimizer"])
    return convert_to_numpy(state)


def max_difference(a, b) -> float:
    if isinstance(a, dict):
        return max((max_difference(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, (list, tuple)):
        return max((max_difference(x, y) for x, y in zip(a, b)), default=0.0)
    if isinstance(a, np.ndarray) and a.dtype.kind in "fiu":
        return float(np.max(np.abs(a.astype(np.float64) - np.asarray(b, np.float64)))) if a.size else 0.0
    return 0.0 if np.array_equal(np.asarray(a), np.asarray(b)) else float("inf")


def ms_per_update(algo, batches: list, repeats: int) -> float:
    import torch

    learner = algo.learner_group._learner
    timesteps = {"num_env_steps_sampled_lifetime": 100_000}
    learner.joint_update(batches[:2], timesteps=timesteps)  # warm up (CUDA kernels, allocator)
    if learner._device.type == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(repeats):
        learner.joint_update(batches, timesteps=timesteps)
    if learner._device.type == "cuda":
        torch.cuda.synchronize()
    return 1000 * (time.perf_counter() - start) / (repeats * len(batches))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", choices=["cuda", "cpu"], default="cuda")
    parser.add_argument("--updates", type=int, default=20, help="batches per timed joint_update call")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--train-steps", type=int, default=20_000)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "gpu_check.json")
    args = parser.parse_args()

    import ray
    import torch

    torch.set_num_threads(1)
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("gpu_check: no CUDA device visible to torch (use --device cpu for a dry run)")
    gpus = 1 if args.device == "cuda" else 0
    ray.init(num_cpus=2, num_gpus=gpus, include_dashboard=False, log_to_driver=False)
    out: dict = {
        "device": torch.cuda.get_device_name(0) if gpus else platform.processor() or "cpu",
        "torch": torch.__version__,
    }
    try:
        cpu, dev = config(0).build_algo(), config(gpus).build_algo()
        try:
            for algo in (cpu, dev):  # fill each buffer past warm-up
                while len(algo.replay_buffer) < 4096:
                    algo.train()
            batches = [cpu.replay_buffer.sample_columns(1024) for _ in range(args.updates)]
            out["ms_per_update"] = {
                "cpu": round(ms_per_update(cpu, batches, args.repeats), 3),
                ("cuda" if gpus else "cpu, a second learner"): round(ms_per_update(dev, batches, args.repeats), 3),
            }
            # the same update from the same state on both devices
            dev.learner_group._learner.set_state(cpu.learner_group._learner.get_state())
            for algo in (cpu, dev):
                algo.learner_group._learner.joint_update(batches[:1], timesteps={"num_env_steps_sampled_lifetime": 0})
            out["one_update_max_weight_difference"] = max_difference(learner_state(cpu), learner_state(dev))
            # checkpoints across devices: from the device learner into a CPU learner and back
            with tempfile.TemporaryDirectory() as tmp:
                dev.save_to_path(tmp)
                fresh_cpu = config(0).build_algo()
                try:
                    fresh_cpu.restore_from_path(tmp)
                    moved = max_difference(learner_state(dev), learner_state(fresh_cpu))
                    out["checkpoint_to_cpu_max_difference"] = moved
                    fresh_cpu.save_to_path(tmp + "/back")
                    fresh_dev = config(gpus).build_algo()
                    try:
                        fresh_dev.restore_from_path(tmp + "/back")
                        out["checkpoint_back_max_difference"] = max_difference(
                            learner_state(dev), learner_state(fresh_dev)
                        )
                    finally:
                        fresh_dev.stop()
                finally:
                    fresh_cpu.stop()
        finally:
            cpu.stop()
            dev.stop()
        # a short training run with the device learner
        algo = config(gpus, seed=1).build_algo()
        try:
            start, sampled = time.perf_counter(), 0
            while sampled < args.train_steps:
                sampled = algo.train()["env_runners"]["num_env_steps_sampled_lifetime"]
            out["training"] = {
                "env_steps": int(sampled),
                "env_steps_per_s": round(sampled / (time.perf_counter() - start)),
                "greedy_team_return": round(float(algo.evaluate()["env_runners"]["episode_return_mean"]), 3),
            }
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
