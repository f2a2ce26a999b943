"""The delay semantics: delay models and their configuration, the delayed world, and the
delay-aware observation. Imports only RLlib's env and connector interfaces, never the package's
other layers.

Modules, bottom up: ``keys`` (the world's audit keys), ``models`` (constant and random delays),
``config`` (what the user writes, and its per-agent resolution), ``spaces`` (action encoding),
``world`` (the delayed ``MultiAgentEnv``), ``single_agent`` (a one-agent game and back),
``pending_actions`` (the ``PendingActions`` connector).
"""

from rllib_damarl.delays.config import (  # the names of the old module rllib_damarl/delays.py
    DELAY_KEYWORDS,
    AgentDelay,
    AgentID,
    DelayConfig,
    DelayKeywords,
    DelaySpec,
    DelayValue,
    PolicyID,
    Rounding,
    check_episode_length,
    default_initial_action,
    first_choice,
    has_search_space,
    is_search_space,
    resolve_awareness,
    resolve_flags,
    resolve_spec,
)
from rllib_damarl.delays.models import ConstantDelay, DelayModel, RandomDelay
from rllib_damarl.delays.pending_actions import PendingActions
from rllib_damarl.delays.world import DelayedMultiAgentEnv

__all__ = [
    "DELAY_KEYWORDS",
    "AgentDelay",
    "AgentID",
    "ConstantDelay",
    "DelayConfig",
    "DelayKeywords",
    "DelayModel",
    "DelaySpec",
    "DelayValue",
    "DelayedMultiAgentEnv",
    "PendingActions",
    "PolicyID",
    "RandomDelay",
    "Rounding",
    "check_episode_length",
    "default_initial_action",
    "first_choice",
    "has_search_space",
    "is_search_space",
    "resolve_awareness",
    "resolve_flags",
    "resolve_spec",
]
