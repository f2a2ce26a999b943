"""The names the delayed world publishes: its audit keys in ``infos[agent]`` and the agent id of a
single-agent env. A leaf module: the world writes these keys, the connector, DAMA-DDPG's runner and
evaluation read them."""

EXECUTED_ACTION = "executed_action"  # the action executed for the agent in this step
PENDING_ACTIONS = "pending_actions"  # its last ceil(k) + d chosen actions, oldest first
PENDING_DELAYS = "pending_delays"  # slot by slot, the delay each of them was sent with (steps)
ACTION_DELAY = "action_delay"  # the delay of the action chosen in this step (steps)
AGENT = "agent"  # the agent id of a single-agent env in the delayed world
