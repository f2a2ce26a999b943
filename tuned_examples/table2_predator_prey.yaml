# The paper's Table II: predator-prey (dt 0.2 s) with every agent delayed by 0.2, 0.4 or 0.6 s. Each
# trial trains three predators (one shared policy) and the prey with one variant (DAMA, MA, DA, DDPG:
# the grid over centralized_critic x aware); then `damarl crossplay` puts the predators of each run
# against the prey of every run of the same delay and prints the touches-per-episode matrix.
#   damarl train table2_predator_prey
#   damarl crossplay results/table2-predator-prey/<trial DAMA>/... <trial MA>/... --labels DAMA,MA,...
# Expected result: per delay, the DAMA predators score the most touches against the DDPG prey and the
#   DDPG predators the fewest against the DAMA prey; awareness matters more as the delay grows.
# Settings: the paper preset (gamma 0.95, 2x64, lr 0.01, tau 0.01, batch 1024, one update per 100 env
#   steps), dt 0.2 s, 30,000 episodes of 25 steps; the campaign (`damarl campaign run table2`) runs 3
#   seeds per cell (seed 0..2) and evaluates every trial greedily on 100 episodes from seed 10000.
# Run time on 2 CPUs: about 25 minutes per trial (12 trials), plus a minute per crossplay matrix.
table2-predator-prey:
  env: damarl/mpe_tag
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 750000}  # the paper's 30,000 episodes of 25 steps
  config:
    env_config: {dt: 0.2}
    action_delay_s: {grid_search: [0.2, 0.4, 0.6]}
    policy_mapping: {"adversary_*": predator, "agent_*": prey}
    centralized_critic: {grid_search: [true, false]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
