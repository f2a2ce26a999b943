# Quickstart: DAMA-DDPG on cooperative navigation (damarl/mpe_spread, 3 agents) with a 1-step
# action delay for every agent, paper preset, short budget.
# Expected result: the greedy team return rises from below the random policy's (about -79) to above it
#   by 40k env steps. Longer runs of the same task went further: the demo's 150k env steps (`make demo`,
#   seed 0) and the 625k-step runs of docs/results.md (seeds 0..2) ended at
#   measured: docs/data/demo/summary.json final_eval_return = -56.66 (n=1)
#   measured: docs/data/spread_learning/DAMA_k1_s*.json final_eval_return = -44.41 (n=3)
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
