"""RLlib and Ray glue below the algorithms: ``with_delays`` (any AlgorithmConfig), the delayed env's
``env_config`` (``env_config``), env names and building envs (``env_factory``), episode metrics
(``callbacks``), starting policies from checkpoints (``policy_loading``), pickling envs mid-episode
(``env_state``) and the local Ray instance (``local_ray``)."""
