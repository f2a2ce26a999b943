# Quickstart: DAMA-DDPG on cooperative navigation (damarl/mpe_spread, 3 agents) with a 1-step
# action delay for every agent, paper preset, short budget.
# Expected result: the greedy team return rises from about -88 to about -70 by 40k env steps (random
#   policy: -79; measured -69.6); the full 625k-step run reaches about -44 (docs/results.md).
# Run time on 2 CPUs: about 1 minute.
#   damarl train quickstart
#   damarl evaluate results/spread-dama-quickstart --episodes 50
#   damarl plot results/spread-dama-quickstart
spread-dama-quickstart:
  env: damarl/mpe_spread
  run: DAMADDPG
  stop:
    num_env_steps_sampled_lifetime: 40000
  config:
    env_config: {N: 3, max_cycles: 25}
    action_delay: 1
    aware: true
    num_env_runners: 0
    num_envs_per_env_runner: 8
    exploration_anneal_timesteps: 40000
    min_sample_timesteps_per_iteration: 5000
    evaluation_interval: 2
    evaluation_duration: 50
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false, num_envs_per_env_runner: 1}
    seed: 0
