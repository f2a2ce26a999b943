"""The paper's four algorithms as DAMA-DDPG's per-policy switches: name -> (``centralized_critic``,
delay ``aware``). DAMA is the paper's algorithm, MA / DA / DDPG its ablations."""

from __future__ import annotations

VARIANTS: dict[str, tuple[bool, bool]] = {
    "DAMA": (True, True),
    "MA": (True, False),
    "DA": (False, True),
    "DDPG": (False, False),
}


def variant_name(centralized_critic: bool, aware: bool) -> str:
    """The variant these switches make (``variant_name(True, False) == "MA"``)."""
    switches = (bool(centralized_critic), bool(aware))
    return next(name for name, value in VARIANTS.items() if value == switches)
