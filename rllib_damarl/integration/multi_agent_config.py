"""What both algorithms' configs add to RLlib's ``AlgorithmConfig``: the same seed builds the same
policies, per-policy overrides work on frozen configs, and the game's agents with their policies.

:class:`SeededPoliciesConfig` is a mixin placed before the RLlib config class
(``class DAMADDPGConfig(SeededPoliciesConfig, AlgorithmConfig)``).
"""

from __future__ import annotations

from typing import Any

from ray.rllib.algorithms.algorithm_config import AlgorithmConfig, NotProvided
from ray.rllib.utils.annotations import override
from typing_extensions import Self

from rllib_damarl.integration.env_factory import game_agents
from rllib_damarl.integration.with_delays import policy_mapping


class SeededPoliciesConfig:
    """Policies kept sorted by id, per-module overrides built on an unfrozen copy, and
    :meth:`game_agents`."""

    def game_agents(self) -> list[tuple[Any, Any]]:
        """(agent id, policy id) for every agent of the env, in game order (sorted by ``str``); raises
        ValueError where ``policy_mapping_fn`` fails or names a policy not in ``config.policies``."""
        return list(policy_mapping(self, [aid for aid, _ in game_agents(self.env, self.env_config)]).items())

    @override(AlgorithmConfig)
    def multi_agent(self, *, policies=NotProvided, **kwargs) -> Self:
        """As :meth:`AlgorithmConfig.multi_agent`, but the policies are kept sorted by id: modules
        are built (and their weights drawn from the seeded RNG) in ``config.policies`` order, and a
        ``set`` of ids iterates in a per-process hash order, so the same seed would build different
        initial weights for each policy in every run."""
        super().multi_agent(policies=policies, **kwargs)
        if policies is not NotProvided:
            self.policies = dict(sorted(self.policies.items(), key=lambda item: str(item[0])))
        return self

    @override(AlgorithmConfig)
    def get_config_for_module(self, module_id):
        """As RLlib's, but also on a frozen config (RLlib 2.61 copies it frozen, then fails to apply
        the per-module overrides): the override copy is built unfrozen, then frozen."""
        if module_id in self.algorithm_config_overrides_per_module and module_id not in self._per_module_overrides:
            config = self.copy(copy_frozen=False).update_from_dict(
                self.algorithm_config_overrides_per_module[module_id]
            )
            if self._is_frozen:
                config.freeze()
            self._per_module_overrides[module_id] = config
        return super().get_config_for_module(module_id)
