# Different observation delays per agent: DAMA (delay-aware) vs MA on damarl/stop_on_target, two
# agents, agent_0 observing at once and agent_1 seeing its position 3 steps late; 16-step episodes.
# An agent stops on its target only if it knows where it is now: the aware one reconstructs it from
# its pending actions (its last 3 chosen actions), the unaware one cannot. The world aligns the
# episode ends (end padding), so the joint transitions of the centralized critics stay one env step.
# Settings: those of the CI learning test (tests/test_learning.py), 16k env steps.
# Expected result: DAMA's greedy return clearly above MA's. What was measured on 2026-12-16 (the final
#   greedy return, mean over seeds 0, 1, 2: one row each of `damarl plot`'s summary; docs/results.md):
#   measured: docs/data/observation-delays/summary.csv variant=DAMA final_return_mean = -0.72 (n=1)
#   measured: docs/data/observation-delays/summary.csv variant=MA final_return_mean = -6.38 (n=1)
# Run time on 2 CPUs: about 3 minutes per trial, two at a time.
#   damarl train observation_delays        (2 variants x seeds 0, 1, 2)
observation-delays:
  env: damarl/stop_on_target
  run: DAMADDPG
  stop:
    num_env_steps_sampled_lifetime: 16000
  config:
    env_config: {num_agents: 2, max_steps: 16}
    observation_delay: {agent_0: 0, agent_1: 3}
    aware: {grid_search: [true, false]}
    num_env_runners: 0
    num_envs_per_env_runner: 4
    rollout_fragment_length: 16
    actor_lr: 0.001
    critic_lr: 0.001
    gamma: 0.9
    train_batch_size_per_learner: 256
    env_steps_per_update: 4
    num_steps_sampled_before_learning_starts: 1000
    exploration_initial_scale: 0.3
    exploration_final_scale: 0.05
    exploration_anneal_timesteps: 16000
    min_sample_timesteps_per_iteration: 2000
    evaluation_interval: 8
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false, num_envs_per_env_runner: 1}
    seed: {grid_search: [0, 1, 2]}
