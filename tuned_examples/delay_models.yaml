# Delay models in training: what training under a random delay buys when the test delay differs.
# Cooperative navigation (3 agents, dt 0.2 s): the MPE task whose return falls most with the action
#   delay (Fig. 5), so a mismatch between the training and the test delay shows.
# The campaign (`python -m reproduction run delay-models`) trains, seeds 0..2:
#   DAMA at a constant k=2; DAMA with a per-episode random k in [0, 4] (`{uniform: [0, 4]}`), without
#   and with `observe_delay` (the episode's delay in the observation); DAMA with the conservative
#   actuator buffer (`{uniform: [0, 4], per: step, conservative: true}`: the world runs k=4 always);
#   MA at a constant k=2. Then it evaluates every run greedily (100 episodes from seed 10000) under the
#   test delays 0..6 and random delays in [0, 4], per episode and per step (`damarl robustness`).
# Settings: the paper preset (gamma 0.95, 2x64, lr 0.01, tau 0.01, batch 1024, one update per 100 env
#   steps); 8,000 episodes of 25 steps (200k env steps, a third of Fig. 4 and 5's 625k, so that the
#   campaign's 15 runs fit in a few hours on 2 CPUs; docs/results.md gives the returns reached); the
#   preset's exploration anneals from 0.2 to 0 over 625k env steps, so these runs end at 0.136.
# Expected result (our hypotheses, before the runs): each run is best near its training delay; the
#   randomized run trades a little at k=2 for less loss at k in {0, 4}; the conservative run is flat up
#   to 4 and then falls like the rest.
# What the campaign measured (3 seeds, mean over the seeds of each run's 100 test episodes;
#   docs/reproduction.md, "Beyond the paper", tests each hypothesis, and at 3 seeds decides none): the
#   randomized run is above the k=2 run at every test delay, k=2 included (no price showed), and the
#   conservative run is flat up to test delay 4. `returns.N` is the return under the test delay N:
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-random-s*.json returns.2.mean = -59.41 (n=3)
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-k2-s*.json returns.2.mean = -62.73 (n=3)
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-random-s*.json returns.4.mean = -69.10 (n=3)
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-k2-s*.json returns.4.mean = -76.56 (n=3)
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-conservative-s*.json returns.0.mean = -64.62 (n=3)
#   measured: docs/data/reproduction/delay-models/tests/navigation-DAMA-conservative-s*.json returns.4.mean = -64.62 (n=3)
#   reported (Delay models, under every test delay): P(DAMA random k in [0, 4] > DAMA k=2) = 0.93 [0.84, 1.00]
# Run time on 2 CPUs: about 18 minutes per trial.
navigation-delay-models:
  env: damarl/mpe_spread
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 200000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {N: 3, dt: 0.2}
    action_delay: {grid_search: [2, {uniform: [0, 4]}, {uniform: [0, 4], per: step, conservative: true}]}
    aware: true
    num_envs_per_env_runner: 8
    evaluation_interval: 20
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
