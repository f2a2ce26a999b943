# DAMA-PPO on cooperative navigation (damarl/mpe_spread, 3 agents, dt 0.2 s) with a 1-step action
# delay: the four variants DAMA-PPO, MA-PPO, DA-PPO and PPO (centralized_critic x aware), seed 0.
# Expected result (issue 34's campaign, `python -m reproduction run dama-ppo`: DAMA-PPO, MA-PPO and DA-PPO
#   at k=1 and k=4, 5 seeds each; greedy team return of the final 100-episode evaluation, k=1):
#   measured: docs/data/reproduction/dama-ppo/navigation-dt0.2-DAMA-PPO-k1-s*.json final_eval.team_return.mean = -23.60 (n=5)
#   measured: docs/data/reproduction/dama-ppo/navigation-dt0.2-MA-PPO-k1-s*.json final_eval.team_return.mean = -30.67 (n=5)
#   measured: docs/data/reproduction/dama-ppo/navigation-dt0.2-DA-PPO-k1-s*.json final_eval.team_return.mean = -23.67 (n=5)
#   reported (DAMA-PPO, navigation k=1 and k=4): P(DAMA-PPO > MA-PPO) = 1.00 [1.00, 1.00]
#   Delay awareness pays (DAMA-PPO > MA-PPO holds at k=1 and k=4), the centralized value function shows no
#   gain over independent delay-aware PPO (DAMA-PPO > DA-PPO inconclusive at both): docs/dama_ppo.md,
#   "Results". The variant PPO (neither) was not in the campaign. The budget, 2M env steps, is the
#   pilot's (DAMA-PPO, k=4, seed 0: its greedy return had not flattened by 2M; the numbers:
#   docs/dama_ppo.md, "The tuned example's settings").
# Run time on 2 CPUs: one variant, one seed took 22 to 77 min in the campaign, two trials at a time
#   (docs/reproduction.md, "DAMA-PPO"; the machine's speed varied between sessions: docs/dama_ppo.md).
# Settings: MAPPO's reference code's for MPE spread (marlbenchmark/on-policy, train_mpe_spread.sh and
#   its defaults) where RLlib's PPO has the same knob: lr 7e-4, gamma 0.99, GAE lambda 0.95, clip 0.2,
#   10 epochs of minibatches of 3,200 rows (one per epoch in MAPPO; RLlib counts each agent's 3,328
#   rows, its bootstrap rows included, so 11 minibatch steps), gradient-norm clip 10, 2x64 hidden
#   layers, no KL penalty. vf_clip_param is raised from RLlib's 10: RLlib clips the squared value error there, which
#   stops value learning at returns of MPE's scale. The Gaussian's log std is one learned parameter per
#   action dimension (free_log_std), as in MAPPO's and CleanRL's code, not RLlib's default of a network
#   output. No entropy bonus (entropy_coeff 0, as CleanRL's continuous-action PPO), not MAPPO's 0.01:
#   MAPPO's MPE actions are discrete, ours are a Gaussian clipped to the Box (docs/dama_ppo.md says
#   what the pilots with the other two settings did).
#   damarl train dama_ppo_navigation
navigation-dama-ppo:
  env: damarl/mpe_spread
  run: DAMAPPO
  stop:
    num_env_steps_sampled_lifetime: 2000000
  config:
    env_config: {N: 3, dt: 0.2}
    action_delay: 1
    centralized_critic: {grid_search: [true, false]}
    aware: {grid_search: [true, false]}
    num_env_runners: 0
    num_envs_per_env_runner: 8
    rollout_fragment_length: 400
    train_batch_size_per_learner: 3200
    minibatch_size: 3200
    num_epochs: 10
    lr: 0.0007
    gamma: 0.99
    lambda_: 0.95
    clip_param: 0.2
    entropy_coeff: 0.0
    vf_clip_param: 10000.0
    use_kl_loss: false
    grad_clip: 10.0
    _model_config: {fcnet_hiddens: [64, 64], free_log_std: true}
    evaluation_interval: 10
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
    seed: 0
