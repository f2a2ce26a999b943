# The paper's unsignalized intersection (Section V-B, Fig. 8): four vehicles, one per approach, all
# turning left, controlling their acceleration through a 0.4 s or 0.8 s actuation delay (decisions
# at 5 Hz: 2 or 4 steps); DAMA (delay-aware) vs MA (delay-unaware), centralized critics. The paper
# preset with the changes commented below (chosen by the study in docs/results.md).
# Outcome rates (success / crash / stuck) appear as evaluation/env_runners/{success,crash,stuck}_rate;
# test a trial with `damarl evaluate TRIAL_DIR --episodes 100 --seed 10000`.
# Expected result (the paper's): DAMA succeeds nearly always without crashes at both delays; MA reaches
#   less than 40% success at 0.8 s.
# Settings: the campaign (`python -m reproduction run intersection`, seeds 0..4, greedy evaluation on 100
#   episodes from seed 10000) runs this file as it is (the TD3 extension rows), with twin_q false and
#   target_action_noise 0 (the paper's algorithm: single critics), and MA with twin critics and no target
#   smoothing (the control).
# What the campaign measured for this file (the TD3 extension): the success rate of the final policies,
#   mean over the seeds (docs/reproduction.md, the intersection's "Every cell"). Neither DAMA - MA
#   difference is decided by its test: the seeds split into succeeding and stuck runs.
#   measured: docs/data/reproduction/intersection/td3-0.4s-DAMA-s*.json final_eval.success_rate.mean = 0.99 (n=5)
#   measured: docs/data/reproduction/intersection/td3-0.4s-MA-s*.json final_eval.success_rate.mean = 0.51 (n=5)
#   measured: docs/data/reproduction/intersection/td3-0.8s-DAMA-s*.json final_eval.success_rate.mean = 0.79 (n=5)
#   measured: docs/data/reproduction/intersection/td3-0.8s-MA-s*.json final_eval.success_rate.mean = 0.79 (n=5)
#   With the paper's single critics MA at 0.8 s is far above the paper's "< 40%" (the report: does not hold):
#   measured: docs/data/reproduction/intersection/paper-0.8s-MA-s*.json final_eval.success_rate.mean = 0.90 (n=5)
#   The 3-seed study in docs/results.md ran at older code: another draw of these settings.
# Run time on 2 CPUs: about 14 minutes per trial (150k env steps, two trials at a time).
intersection-delays:
  env: damarl/intersection
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 150000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    # 5 Hz decisions (dt 0.2 s, as in the authors' fork; 0.4 s / 0.8 s = 2 / 4 steps), physics at 10 Hz;
    # a clock in the observation and the time-out as a terminal failure (-1, as a crash): without
    # them, waiting forever looked free to the critics and runs collapsed to "stuck"
    env_config: {policy_frequency: 5, simulation_frequency: 10, duration: 20.0,
                 observe_time: true, timeout_reward: -1.0}
    action_delay_s: {grid_search: [0.4, 0.8]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    gamma: 0.99
    # TD3's additions (clipped double-Q, target policy smoothing): without them the greedy policies
    # swung between 100% success and "all wait" late in training on some seeds
    twin_q: true
    target_action_noise: 0.2
    env_steps_per_update: 10  # 10x the paper preset's replay ratio: much faster on this sparse task
    exploration_anneal_timesteps: 150000
    exploration_initial_scale: 0.4  # 2x the preset: 2 m/s^2 std
    exploration_final_scale: 0.2  # a noise floor: annealed to 0, the policies can collapse to "all wait" (stuck)
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
