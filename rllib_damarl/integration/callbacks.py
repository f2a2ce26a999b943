"""Task metrics in RLlib's results: each env that reports ``episode_metrics()`` gets them logged."""

from __future__ import annotations

from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.utils.annotations import override

from rllib_damarl.delays.world import find_env


class EpisodeMetrics(RLlibCallback):
    """Logs the innermost env's ``episode_metrics()`` at every episode end (mean over the last 100
    episodes), e.g. ``result["env_runners"]["touches_per_episode"]`` on ``damarl/mpe_tag``: the
    predator-prey contacts summed over the episode. Works on local and remote env runners and in
    evaluation; the metric counts only steps the world really simulated (not observation-delay
    flush steps)."""

    @override(RLlibCallback)
    def on_episode_end(self, *, episode, env_runner=None, metrics_logger=None, env=None, env_index=0, **kwargs):
        if env is None or metrics_logger is None:
            return
        sub_env = env.envs[env_index] if hasattr(env, "envs") else env
        source = find_env(sub_env, lambda e: hasattr(e, "episode_metrics"))
        if source is None:
            return
        for key, value in source.episode_metrics().items():
            metrics_logger.log_value(key, value, reduce="mean", window=100)
