"""The DAMA-PPO torch Learner: RLlib's PPO learner and losses, with the joint value input.

The losses are ``PPOTorchLearner``'s unchanged (clipped surrogate, value loss, entropy, KL). What
differs is the learner connector pipeline: after RLlib's PPO learner has put
``AddOneTsToEpisodesAndTruncate`` first and ``GeneralAdvantageEstimation`` last, this learner
inserts :class:`~rllib_damarl.algorithms.dama_ppo.joint_observations.JointObservations` right after
``AddObservationsFromEpisodesToBatch``::

    AddOneTsToEpisodesAndTruncate -> [user pieces] -> AddObservationsFromEpisodesToBatch
    -> JointObservations -> AddColumnsFromEpisodesToTrainBatch -> ... -> AgentToModuleMapping
    -> BatchIndividualItems -> NumpyToTensor -> GeneralAdvantageEstimation

so the centralized modules' batches carry the ``joint_obs`` column, GAE's value forward pass
(``compute_values``) reads it (advantages and value targets from the central values), and so does
the value loss. Without a centralized policy nothing is inserted: RLlib's PPO learner as it is.

Its state adds what RLlib 2.61's ``PPOLearner`` leaves out of checkpoints: every module's adaptive
KL coefficient (``curr_kl_coeffs_per_module``, which ``use_kl_loss`` raises or lowers after every
update) and its scheduled entropy coefficient's current value (set after each update, read by the
next); without them a restored run would start again from ``kl_coeff`` and the schedule's first value.
"""

from __future__ import annotations

import torch
from ray.rllib.algorithms.ppo.torch.ppo_torch_learner import PPOTorchLearner
from ray.rllib.connectors.learner import AddObservationsFromEpisodesToBatch
from ray.rllib.utils.annotations import override

from rllib_damarl.algorithms.dama_ppo.joint_observations import JointObservations
from rllib_damarl.algorithms.dama_ppo.torch.dama_ppo_torch_rl_module import CENTRALIZED_CRITIC, JOINT_OBS_LAYOUT

STATE_KL_COEFFS = "curr_kl_coeffs"  # the learner state's key: module id -> its current KL coefficient
STATE_ENTROPY_COEFFS = "curr_entropy_coeffs"  # module id -> its scheduled entropy coefficient's current value


class DAMAPPOTorchLearner(PPOTorchLearner):
    """See the module docstring."""

    @override(PPOTorchLearner)
    def get_state(self, components=None, *, not_components=None, **kwargs):
        state = super().get_state(components, not_components=not_components, **kwargs)
        if self._check_component(STATE_KL_COEFFS, components, not_components):
            state[STATE_KL_COEFFS] = {mid: float(v.item()) for mid, v in self.curr_kl_coeffs_per_module.items()}
        if self._check_component(STATE_ENTROPY_COEFFS, components, not_components):
            state[STATE_ENTROPY_COEFFS] = {
                mid: float(s.get_current_value().item())
                for mid, s in self.entropy_coeff_schedulers_per_module.items()
                if s.use_schedule
            }
        return state

    @override(PPOTorchLearner)
    def set_state(self, state) -> None:
        super().set_state(state)
        with torch.no_grad():
            for mid, value in state.get(STATE_KL_COEFFS, {}).items():
                if mid in self.module.keys():
                    self.curr_kl_coeffs_per_module[mid].fill_(value)
            for mid, value in state.get(STATE_ENTROPY_COEFFS, {}).items():
                scheduler = self.entropy_coeff_schedulers_per_module[mid] if mid in self.module.keys() else None
                if scheduler is not None and scheduler.use_schedule:
                    scheduler.get_current_value().fill_(value)

    @override(PPOTorchLearner)
    def build(self) -> None:
        super().build()
        self.add_joint_observations()

    def centralized_modules(self) -> dict:
        """module id -> the joint input's layout, for the modules with a centralized critic."""
        out = {}
        for mid in self.module.keys():
            mc = self.module[mid].unwrapped().model_config or {}
            if mc.get(CENTRALIZED_CRITIC):
                out[mid] = [tuple(row) for row in mc[JOINT_OBS_LAYOUT]]
        return out

    def add_joint_observations(self) -> None:
        """Inserts the JointObservations piece (once) if any module has a centralized critic."""
        central = self.centralized_modules()
        pipeline = self._learner_connector
        if not central or pipeline is None:
            return
        if any(isinstance(piece, JointObservations) for piece in pipeline.connectors):
            return
        layouts = set(map(tuple, central.values()))
        if len(layouts) != 1:
            raise ValueError(f"DAMA-PPO: the centralized policies disagree on the game's agents: {sorted(layouts)}")
        if not any(type(piece) is AddObservationsFromEpisodesToBatch for piece in pipeline.connectors):
            # (RLlib's insert_after would append at the end, after GAE, without a word)
            raise ValueError(
                "DAMA-PPO: a centralized critic needs RLlib's default learner connector pieces "
                "(add_default_connectors_to_learner_pipeline=True)"
            )
        piece = JointObservations(layout=next(iter(layouts)), centralized=set(central))
        pipeline.insert_after(AddObservationsFromEpisodesToBatch, piece)
