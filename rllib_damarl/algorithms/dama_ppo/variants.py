"""DAMA-PPO's four variants as per-policy switches: name -> (``centralized_critic``, delay ``aware``).
DAMA-PPO is the delay-aware MAPPO; MA-PPO (MAPPO on the raw observation), DA-PPO (independent PPO,
delay-aware) and PPO (independent, unaware) are its ablations, as DAMA-DDPG's DAMA / MA / DA / DDPG."""

from __future__ import annotations

VARIANTS: dict[str, tuple[bool, bool]] = {
    "DAMA-PPO": (True, True),
    "MA-PPO": (True, False),
    "DA-PPO": (False, True),
    "PPO": (False, False),
}


def variant_name(centralized_critic: bool, aware: bool) -> str:
    """The variant these switches make (``variant_name(True, False) == "MA-PPO"``)."""
    switches = (bool(centralized_critic), bool(aware))
    return next(name for name, value in VARIANTS.items() if value == switches)
