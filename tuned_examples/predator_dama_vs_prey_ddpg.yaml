# Mixed variants in one run (Table II's setting): DAMA predators (shared policy, centralized critic,
# delay-aware) against a DDPG prey (own critic, delay-unaware), every agent delayed by 0.4 s, dt 0.2 s.
# Shows per-policy overrides and pattern mappings in YAML.
# Expected result: touches per episode rise well above the random-policy level (about 0.2).
# Run time on 2 CPUs: about 25 minutes.
predator-dama-vs-prey-ddpg:
  env: damarl/mpe_tag
  run: DAMADDPG
  stop: {num_env_steps_sampled_lifetime: 625000}
  config:
    num_env_runners: 0  # the serial loop (the committed runs); the default samples during updates
    env_config: {dt: 0.2}
    action_delay_s: 0.4
    policies: [predator, prey]
    policy_mapping: {"adversary_*": predator, "agent_*": prey}
    policy_overrides: {prey: {centralized_critic: false}}
    aware: {predator: true, prey: false}
    num_envs_per_env_runner: 8
    evaluation_interval: 25
    evaluation_duration: 100
    evaluation_duration_unit: episodes
    evaluation_config: {explore: false}
