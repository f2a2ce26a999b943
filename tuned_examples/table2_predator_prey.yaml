# The paper's Table II: predator-prey (dt 0.2 s) with every agent delayed by 0.2, 0.4 or 0.6 s. Each
# trial trains three predators (one shared policy) and the prey with one variant (DAMA, MA, DA, DDPG:
# the grid over centralized_critic x aware); then `damarl crossplay` puts the predators of each run
# against the prey of every run of the same delay and prints the touches-per-episode matrix.
#   damarl train table2_predator_prey
#   damarl crossplay results/table2-predator-prey/<trial DAMA>/... <trial MA>/... --labels DAMA,MA,...
# Expected result (the paper's): per delay, the DAMA predators score the most touches against the DDPG
#   prey and the DDPG predators the fewest against the DAMA prey; awareness matters more as the delay grows.
# What the campaign measures: docs/reproduction.md, Table II (every cell, the cross-play matrices, the
#   aggregate view); 1 of its 20 comparisons holds, 2 do not, 17 are inconclusive. The predators, pooled
#   over the delays (each run's touches against every prey run):
#   reported (Table II, the predators): P(DAMA > MA) = 0.65 [0.44, 0.85]
#   reported (Table II, the predators): P(DAMA > DA) = 0.09 [0.00, 0.24]
# Settings: the paper preset (gamma 0.95, 2x64, lr 0.01, tau 0.01, batch 1024, one update per 100 env
#   steps), dt 0.2 s, the paper's 30,000 episodes of 25 steps (750k env steps; the preset's exploration
#   anneals from 0.2 to 0 over 625k env steps, so the last 125k run at 0); the campaign (`python -m
#   reproduction run table2`) runs the paper's 5 seeds per cell (seeds 0..4) and evaluates every trial
#   greedily on 100 episodes from seed 10000.
# Run time on 2 CPUs: about 9 minutes per trial, two at a time (12 trials per seed), plus a minute per
#   crossplay matrix.
table2-predator-prey:
  env: damarl/mpe_tag
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 750000}  # the paper's 30,000 episodes of 25 steps
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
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
