# The paper's Fig. 4: DAMA, MA, DA and DDPG on the three MPE tasks, every agent with a 1-step action
# delay, the paper's dt per task (0.1 s communication, 0.2 s navigation and predator-prey), paper preset,
# 25,000 episodes of 25 steps (625k env steps: our budget; the paper's text gives none for Fig. 4).
# Settings: the paper preset of the authors' code (gamma 0.95, 2x64 actor and critic, lr 0.01, tau 0.01,
#   batch 1024, one update per 100 env steps, exploration 0.2 annealed to 0 over the 625k env steps);
#   greedy evaluation on 100 episodes every 62,500 env steps.
#   The paper's table says gamma 0.99 and 2x128: the campaign runs navigation and predator-prey once
#   more at those (3 seeds).
# Variants are the grid over centralized_critic x aware: (T,T)=DAMA, (T,F)=MA, (F,T)=DA, (F,F)=DDPG.
# Predator-prey here trains predators and prey together (both with the same variant); the paper's
#   Fig. 4c trains the predators against a fixed prey, which the campaign does (`python -m reproduction
#   run fig4`: the prey of one DDPG run, frozen with policies_to_train and load_policies; 5 seeds 0..4).
# Expected result (the paper's): DAMA outperforms the other variants in all three tasks, DDPG is worst.
# What the campaign measured (5 seeds, greedy test on 100 episodes from seed 10000, mean over the seeds;
#   docs/reproduction.md, Fig. 4, tests each comparison): DAMA has the best mean in communication and
#   navigation, and on predator-prey the decentralized DA predators lead:
#   measured: docs/data/reproduction/fig4/communication-DAMA-s*.json final_eval.team_return.mean = -25.07 (n=5)
#   measured: docs/data/reproduction/fig4/communication-MA-s*.json final_eval.team_return.mean = -31.64 (n=5)
#   measured: docs/data/reproduction/fig4/navigation-DAMA-s*.json final_eval.team_return.mean = -55.88 (n=5)
#   measured: docs/data/reproduction/fig4/navigation-MA-s*.json final_eval.team_return.mean = -60.73 (n=5)
#   measured: docs/data/reproduction/fig4/predator-prey-DAMA-s*.json final_eval.touches_per_episode.mean = 1.29 (n=5)
#   measured: docs/data/reproduction/fig4/predator-prey-DA-s*.json final_eval.touches_per_episode.mean = 2.36 (n=5)
#   reported (Fig. 4, communication and navigation): P(DAMA > MA) = 0.80 [0.58, 1.00]
#   Navigation at dt 0.1 s instead (docs/results.md, "Cooperative navigation, 1-step delay": DAMA,
#   625k env steps, seeds 0..2, the final greedy evaluation of 100 episodes):
#   measured: docs/data/spread_learning/DAMA_k1_s*.json final_eval_return = -44.41 (n=3)
# Run time on 2 CPUs: about 15 minutes per trial (12 trials per seed; run trials in parallel with
#   --num-cpus or a cluster: --address auto).
cooperative-communication:
  env: damarl/mpe_speaker_listener
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {dt: 0.1, continuous_actions: {speaker_0: false, listener_0: true}}
    action_delay: 1
    centralized_critic: {grid_search: [true, false]}
    aware: {grid_search: [true, false]}
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
cooperative-navigation:
  env: damarl/mpe_spread
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {N: 3, dt: 0.2}
    action_delay: 1
    centralized_critic: {grid_search: [true, false]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
predator-prey:
  env: damarl/mpe_tag
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {dt: 0.2}
    action_delay: 1
    policy_mapping: {"adversary_*": predator, "agent_*": prey}
    centralized_critic: {grid_search: [true, false]}
    aware: {grid_search: [true, false]}
    num_envs_per_env_runner: 8
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
