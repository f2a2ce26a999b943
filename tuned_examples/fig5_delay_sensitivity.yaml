# The paper's Fig. 5: delay sensitivity, DAMA vs MA, action delay k = 0..10 steps for every agent, on
# cooperative communication (dt 0.1 s) and cooperative navigation (dt 0.2 s), paper preset, 625k env
# steps (25,000 episodes of 25 steps: our budget; the paper's text gives none for Fig. 5), the paper's
# 5 seeds (--num-samples 5). `damarl plot` draws return vs k per variant.
# Settings: the paper preset (gamma 0.95, 2x64, lr 0.01, tau 0.01, batch 1024, one update per 100 env
#   steps, exploration 0.2 annealed to 0 over the 625k env steps).
#   The campaign (`python -m reproduction run fig5`) runs both tasks at dt 0.1 s and 0.2 s (the paper's
#   Fig. 5a-d), k in {0, 1, 2, 4, 7, 10}, seeds 0..4, each trial evaluated greedily on 100 episodes from
#   seed 10000.
# Expected result (the paper's): both degrade as k grows; DAMA stays above MA and the gap widens with k,
#   except below 0.2 s, where MA can be slightly better (Fig. 5c).
# What the campaign measures: docs/reproduction.md, Fig. 5 (every cell, the DAMA - MA gap at each k and
#   the test of its two ends, the aggregate view); 12 of its 28 comparisons hold, 16 are inconclusive.
#   The longest delays of this file's two sweeps (greedy team return, 5 seeds each):
#   measured: docs/data/reproduction/fig5/communication-dt0.1-DAMA-k10-s*.json final_eval.team_return.mean = -50.00 (n=5)
#   measured: docs/data/reproduction/fig5/communication-dt0.1-MA-k10-s*.json final_eval.team_return.mean = -68.83 (n=5)
#   measured: docs/data/reproduction/fig5/navigation-dt0.2-DAMA-k10-s*.json final_eval.team_return.mean = -83.93 (n=5)
#   measured: docs/data/reproduction/fig5/navigation-dt0.2-MA-k10-s*.json final_eval.team_return.mean = -107.76 (n=5)
#   reported (Fig. 5, every delay): P(DAMA > MA) = 0.82 [0.77, 0.87]
#   reported (Fig. 5, k >= 4): P(DAMA > MA) = 0.96 [0.92, 1.00]
# Run time on 2 CPUs: about 7 minutes per trial, two at a time (22 trials per task and seed).
communication-delay-sweep:
  env: damarl/mpe_speaker_listener
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {dt: 0.1, continuous_actions: {speaker_0: false, listener_0: true}}
    action_delay: {grid_search: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}
    aware: {grid_search: [true, false]}
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
navigation-delay-sweep:
  env: damarl/mpe_spread
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {N: 3, dt: 0.2}
    action_delay: {grid_search: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
