# The paper's unsignalized intersection (Section V-B, Fig. 8): four vehicles, one per approach, all
# turning left, controlling their acceleration through a 0.4 s or 0.8 s actuation delay (dt 0.1 s:
# 4 or 8 steps); DAMA (delay-aware) vs MA (delay-unaware), centralized critics, paper preset.
# Outcome rates (success / crash / stuck) appear as evaluation/env_runners/{success,crash,stuck}_rate.
# Expected result (the paper's): DAMA succeeds nearly always without crashes at both delays; MA is
#   clearly worse at 0.8 s (the paper reports < 40% success). Not yet measured here (issue 5's
#   learning runs are still to do); the env itself: a scripted opposite-pairs-first policy succeeds
#   in 50/50 seeded episodes, constant speed crashes in 43/50.
# Run time on 2 CPUs: the env steps at about 1.2-1.7k env-steps/s raw; budget about 30-40 minutes
#   per trial for 1M env steps (4 trials per seed).
intersection-delays:
  env: damarl/intersection
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 150000}
  config:
    # 5 Hz decisions (dt 0.2 s, as in the authors' fork; 0.4 s / 0.8 s = 2 / 4 steps), physics at 10 Hz
    env_config: {policy_frequency: 5, simulation_frequency: 10, duration: 20.0}
    action_delay_s: {grid_search: [0.4, 0.8]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    gamma: 0.99
    env_steps_per_update: 25  # 4x the paper preset's replay ratio: much faster on this sparse task
    exploration_anneal_timesteps: 150000
    exploration_initial_scale: 0.4  # 2x the preset: 2 m/s^2 std
    exploration_final_scale: 0.2  # a noise floor: annealed to 0, the policies can collapse to "all wait" (stuck)
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
