"""The DAMA-DDPG torch Learner: the paper's losses over a time-aligned joint batch.

For every agent j (policy p = policy(j), the game's agents in sorted order, batch of B env steps):

    critic input  z_j(x, a) = [x_j, x_others..., a_j, a_others...]   own agent first (centralized)
                            = [x_j, a_j]                              (decentralized critic)
    target        y_j  = r_j + gamma * (1 - term_j) * Q'_p(z_j(x', a')),  a'_l = mu'_{p(l)}(x'_l)
    critic loss   L_p  = mean over p's agents and the batch of (Q_p(z_j(x, a)) - y_j)^2
    actor loss    J_p  = -mean Q_p(z_j(x, a with a_j := mu_p(x_j))) + reg * mean(pre_j^2)

With ``twin_q`` (clipped double-Q, TD3 / MATD3) each policy has two critics, the target takes the
smaller one, ``y_j = r_j + gamma * (1 - term_j) * min(Q'_p1, Q'_p2)(z_j(x', a'))``, both regress on
it, and the actor ascends Q_p1; with ``target_action_noise`` the target actions a'_l carry clipped
noise (target policy smoothing, done in the module's ``forward_target``).

"Own agent first" is how a critic shared by several agents (parameter sharing) knows whose row it
is scoring; with one agent per policy it is a fixed permutation of the paper's joint input. Each
optimizer gets the gradient of its own loss only (the actor loss never reaches critic weights).
Episodes that end by truncation (MPE's time limit) bootstrap; only termination stops it.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.torch.torch_learner import TorchLearner

from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import (
    ACTOR_PRE,
    PI_ACTION,
    TARGET_NEXT_ACTION,
)


class DAMADDPGTorchLearner(TorchLearner):
    def build(self) -> None:
        super().build()
        self.module.foreach_module(lambda mid, m: m.unwrapped().make_target_networks())
        # The game: agents in order, each with (policy, slot in that policy's batch columns).
        any_module = next(iter(self.module._rl_modules.values())).unwrapped()
        self._agents: list[tuple[Any, str, int]] = [tuple(row) for row in any_module.model_config["game_agents"]]
        self._losses: dict[tuple[str, str], torch.Tensor] = {}

    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        module = self.module[module_id].unwrapped()
        for name, nets, lr in (("actor", [module.actor], config.actor_lr), ("critic", module.critics(), config.critic_lr)):
            params = [p for net in nets for p in self.get_parameters(net)]
            self.register_optimizer(module_id=module_id, optimizer_name=name,
                                    optimizer=torch.optim.Adam(params, foreach=True), params=params,
                                    lr_or_lr_schedule=lr)

    @staticmethod
    def _set_optimizer_lr(optimizer: torch.optim.Optimizer, lr) -> None:
        """As RLlib's, but as a Python float: RLlib's schedules hand over a tensor, which the
        ``foreach`` Adam refuses ("lr as a Tensor is not supported for capturable=False")."""
        for g in optimizer.param_groups:
            g["lr"] = float(lr)

    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        raise NotImplementedError("DAMA-DDPG's losses are joint over all policies: see compute_losses()")

    def compute_losses(self, *, fwd_out, batch):
        modules = {pid: self.module[pid].unwrapped() for pid in batch}
        # Per agent j, tensors of shape (B, ...): x_j, x'_j, a_j (critic units), a'_j, mu(x_j), pre_j, r_j, term_j.
        x, x_next, a, a_next, pi, pre, r, term = ({} for _ in range(8))
        for aid, pid, i in self._agents:
            b, out, m = batch[pid], fwd_out[pid], modules[pid]
            x[aid], x_next[aid] = b[Columns.OBS][:, i].float(), b[Columns.NEXT_OBS][:, i].float()
            a[aid] = m.actions_to_critic_input(b[Columns.ACTIONS][:, i])
            a_next[aid], pi[aid], pre[aid] = out[TARGET_NEXT_ACTION][:, i], out[PI_ACTION][:, i], out[ACTOR_PRE][:, i]
            r[aid], term[aid] = b[Columns.REWARDS][:, i].float(), b[Columns.TERMINATEDS][:, i].float()

        def critic_input(j, obs, acts, centralized):  # (B, critic_input_dim)
            order = [j] + [l for l, _, _ in self._agents if l != j] if centralized else [j]
            return torch.cat([obs[l] for l in order] + [acts[l] for l in order], dim=-1)

        losses = {}
        for pid, module in modules.items():
            cfg = self.config.get_config_for_module(pid)
            mine = [aid for aid, p, _ in self._agents if p == pid]
            q, y, q_pi, reg = [], [], [], []
            for j in mine:
                with torch.no_grad():  # y = r_j + gamma * (1 - term_j) * Q'(x', mu'(x'))  (min over twins)
                    z_next = critic_input(j, x_next, a_next, cfg.centralized_critic)
                    q_next = torch.stack([tc(z_next).squeeze(-1) for tc in module.target_critics()]).min(0).values
                    y.append(r[j] + cfg.gamma * (1.0 - term[j]) * q_next)
                z = critic_input(j, x, a, cfg.centralized_critic)
                q.append(torch.stack([c(z).squeeze(-1) for c in module.critics()]))  # (n_critics, B)
                a_with_pi = {**a, j: pi[j]}  # own action from the current actor, the others' from replay
                q_pi.append(module.critic(critic_input(j, x, a_with_pi, cfg.centralized_critic)).squeeze(-1))
                reg.append((pre[j] ** 2).mean())
            q, y, q_pi = torch.stack(q), torch.stack(y), torch.stack(q_pi)  # (n_agents, n_critics, B), (n_agents, B) x2
            critic_loss = F.mse_loss(q, y.unsqueeze(1).expand_as(q)) * q.shape[1]  # the sum of each critic's loss
            actor_loss = -q_pi.mean() + cfg.actor_regularization * torch.stack(reg).mean()
            self._losses[(pid, "critic")], self._losses[(pid, "actor")] = critic_loss, actor_loss
            self.metrics.log_dict(
                {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": q.mean(), "target_mean": y.mean()},
                key=pid, window=1,
            )
            losses[pid] = critic_loss + actor_loss  # RLlib's total_loss log only; gradients come from _losses
        return losses

    def compute_gradients(self, loss_per_module, **kwargs):
        """Critic parameters get the gradient of the critic losses only, actor parameters that of the
        actor losses only. Policy p's losses involve no other policy's trainable parameters (the
        other agents' actions come from the buffer, targets are constants), so one ``autograd.grad``
        of the summed critic losses and one of the summed actor losses give every optimizer exactly
        the gradient of its own loss."""
        grads = {}
        for name in ("critic", "actor"):
            params = {}
            for pid in loss_per_module:
                for opt_name, optim in self.get_optimizers_for_module(pid):
                    if opt_name == name:
                        params.update(self.filter_param_dict_for_optimizer(self._params, optim))
            loss = sum(self._losses[(pid, name)] for pid in loss_per_module)
            gs = torch.autograd.grad(loss, list(params.values()), retain_graph=name == "critic", allow_unused=True)
            grads.update({ref: torch.zeros_like(p) if g is None else g for (ref, p), g in zip(params.items(), gs)})
        self._losses.clear()
        return grads

    @torch.no_grad()
    def after_gradient_based_update(self, *, timesteps):
        super().after_gradient_based_update(timesteps=timesteps)
        for pid, module in self.module._rl_modules.items():
            tau = self.config.get_config_for_module(pid).tau
            for main, target in module.unwrapped().get_target_network_pairs():
                # theta' <- tau * theta + (1 - tau) * theta'
                torch._foreach_lerp_(list(target.parameters()), list(main.parameters()), tau)
