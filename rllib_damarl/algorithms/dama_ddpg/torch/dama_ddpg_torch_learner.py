"""The DAMA-DDPG torch Learner: the paper's losses over a time-aligned joint batch.

For every agent j (policy p = policy(j), the game's agents in sorted order, batch of B env steps):

    critic input  z_j(x, a) = [x_j, x_others..., a_j, a_others...]   own agent first (centralized;
                                                                      others: every other agent, or
                                                                      those of ``critic_policies``)
                            = [x_j, a_j]                              (decentralized critic)
    target        y_j  = r_j + gamma * (1 - term_j) * Q'_p(z_j(x', a')),  a'_l = mu'_{p(l)}(x'_l)
    critic loss   L_p  = mean over p's agents and the batch of (Q_p(z_j(x, a)) - y_j)^2
    actor loss    J_p  = -mean Q_p(z_j(x, a with a_j := mu_p(x_j))) + reg * mean(pre_j^2)
                  (``actor_loss_others="policy"``: also a_l := mu_{p(l)}(x_l) for every other l,
                  without gradient; the gradient flows through mu_p(x_j) only)

With ``twin_q`` (clipped double-Q, TD3 / MATD3) each policy has two critics, the target takes the
smaller one, ``y_j = r_j + gamma * (1 - term_j) * min(Q'_p1, Q'_p2)(z_j(x', a'))``, both regress on
it, and the actor ascends Q_p1; with ``target_action_noise`` the target actions a'_l carry clipped
noise (target policy smoothing, done in the module's ``forward_target``).

"Own agent first" is how a critic shared by several agents (parameter sharing) knows whose row it
is scoring; with one agent per policy it is a fixed permutation of the paper's joint input. Each
optimizer gets the gradient of its own loss only (the actor loss never reaches critic weights).
Episodes that end by truncation (MPE's time limit) bootstrap; only termination stops it.

How it is computed (the same losses, fewer tensor ops): all agents' observations and actions are
concatenated once per batch into the joint input ``J = [x_1..x_N, a_1..a_N]`` (and ``J'`` with the
target actions); agent j's critic input ``z_j`` is a fixed column selection of ``J`` (for a
centralized critic a permutation, applied to the first layer's weight columns instead), and its
actor-loss input differs from ``z_j`` only in the own-action columns, so the first critic layer
of the actor loss reuses ``W1 z_j`` and adds ``W1[:, own action] (mu(x_j) - a_j)``. Measured on
this CPU this is about as fast as per-agent concatenation (the update is bound by the matrix
products, docs/performance.md); it is kept for its fewer ops. :meth:`joint_update` runs a number of such
updates back to back without RLlib's per-call ``Learner.update`` plumbing (batch conversion,
minibatch iterator, per-update metrics reduction); the losses' metrics are logged for the last.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from ray.rllib.core import ALL_MODULES
from ray.rllib.core.columns import Columns
from ray.rllib.core.learner.torch.torch_learner import TorchLearner
from ray.rllib.utils.annotations import override
from ray.rllib.utils.metrics import (
    NUM_ENV_STEPS_TRAINED,
    NUM_ENV_STEPS_TRAINED_LIFETIME,
    NUM_MODULE_STEPS_TRAINED,
    NUM_MODULE_STEPS_TRAINED_LIFETIME,
)

from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import (
    ACTOR_PRE,
    PI_ACTION,
    TARGET_NEXT_ACTION,
    critic_view,
)


class DAMADDPGTorchLearner(TorchLearner):
    @override(TorchLearner)
    def build(self) -> None:
        super().build()
        self.module.foreach_module(lambda mid, m: m.unwrapped().make_target_networks())
        # The game: agents in order, each with (policy, slot in that policy's batch columns).
        any_module = next(iter(self.module._rl_modules.values())).unwrapped()
        self._agents: list[tuple[Any, str, int]] = [tuple(row) for row in any_module.model_config["game_agents"]]
        self._losses: dict[tuple[str, str], torch.Tensor] = {}
        self._log_losses = True  # joint_update logs the losses of its last update only
        self._critic_columns = self._critic_input_columns()

    def _critic_input_columns(self) -> dict[tuple[str, int], tuple[_Columns, tuple[int, int]]]:
        """(policy, agent index) -> (columns of J that make z_j, (start, width) of a_j in z_j).

        ``J = [x_1..x_N, a_1..a_N]`` in game order; ``z_j = [x_j, x_others.., a_j, a_others..]``
        (own agent first; the others in game order, those of ``critic_policies`` if set) for a
        centralized critic, ``[x_j, a_j]`` for a decentralized one."""
        specs = {pid: m.unwrapped() for pid, m in self.module._rl_modules.items()}
        obs_w = [specs[pid].obs_dim for _, pid, _ in self._agents]
        act_w = [specs[pid].act_width for _, pid, _ in self._agents]
        obs_at = [sum(obs_w[:k]) for k in range(len(obs_w))]
        act_at = [sum(obs_w) + sum(act_w[:k]) for k in range(len(act_w))]
        out, device = {}, self._device
        for j, (_, pid, _) in enumerate(self._agents):
            config = self.config.get_config_for_module(pid)
            seen = critic_view(pid, config)
            others = [k for k, (_, q, _) in enumerate(self._agents) if k != j and (seen is None or q in seen)]
            order = [j] + others if config.centralized_critic else [j]
            cols = [c for k in order for c in range(obs_at[k], obs_at[k] + obs_w[k])]
            own_at = len(cols)
            cols += [c for k in order for c in range(act_at[k], act_at[k] + act_w[k])]
            out[(pid, j)] = (_Columns(cols, sum(obs_w) + sum(act_w), device), (own_at, act_w[j]))
        return out

    @override(TorchLearner)
    def configure_optimizers_for_module(self, module_id, config=None) -> None:
        module = self.module[module_id].unwrapped()
        for name, nets, lr in (
            ("actor", [module.actor], config.actor_lr),
            ("critic", module.critics(), config.critic_lr),
        ):
            params = [p for net in nets for p in self.get_parameters(net)]
            self.register_optimizer(
                module_id=module_id,
                optimizer_name=name,
                optimizer=torch.optim.Adam(params, fused=True),
                params=params,
                lr_or_lr_schedule=lr,
            )

    @staticmethod
    @override(TorchLearner)
    def _set_optimizer_lr(optimizer: torch.optim.Optimizer, lr) -> None:
        """As RLlib's, but as a Python float: RLlib's schedules hand over a tensor, which a
        non-capturable fused or foreach Adam refuses ("lr as a Tensor is not supported ...")."""
        for g in optimizer.param_groups:
            g["lr"] = float(lr)

    @override(TorchLearner)
    def compute_loss_for_module(self, *, module_id, config, batch, fwd_out):
        raise NotImplementedError("DAMA-DDPG's losses are joint over all policies: see compute_losses()")

    @override(TorchLearner)
    def compute_losses(self, *, fwd_out, batch):
        modules = {pid: self.module[pid].unwrapped() for pid in batch}
        agents = self._agents
        # Per agent j, tensors of shape (B, ...): x_j, x'_j, a_j (critic units), a'_j = mu'(x'_j), mu(x_j), pre_j.
        x, x_next, a, a_next, pi, pre = ([] for _ in range(6))
        for _, pid, i in agents:
            b, out, m = batch[pid], fwd_out[pid], modules[pid]
            x.append(b[Columns.OBS][:, i].float())
            x_next.append(b[Columns.NEXT_OBS][:, i].float())
            a.append(m.actions_to_critic_input(b[Columns.ACTIONS][:, i]))
            a_next.append(out[TARGET_NEXT_ACTION][:, i])
            pi.append(out[PI_ACTION][:, i])
            pre.append(out[ACTOR_PRE][:, i])
        J = torch.cat(x + a, dim=-1)  # (B, sum of obs + action widths), agents in game order
        with torch.no_grad():
            J_next = torch.cat(x_next + a_next, dim=-1)

        losses, J_pi = {}, None
        for pid, module in modules.items():
            if not self.should_module_be_updated(pid):
                continue
            cfg = self.config.get_config_for_module(pid)
            q, y, q_pi, reg = [], [], [], []
            for j in (k for k, (_, p, _) in enumerate(agents) if p == pid):
                cols, own = self._critic_columns[(pid, j)]
                r, term = (batch[pid][c][:, agents[j][2]].float() for c in (Columns.REWARDS, Columns.TERMINATEDS))
                with torch.no_grad():  # y = r_j + gamma * (1 - term_j) * Q'(x', mu'(x'))  (min over twins)
                    q_next = torch.stack([_critic(tc, J_next, cols).squeeze(-1) for tc in module.target_critics()])
                    y.append(r + cfg.gamma * (1.0 - term) * q_next.min(0).values)
                h = _first_layer(module.critic[0], J, cols)  # W1 z_j + b1: (B, hidden)
                # The actor's input: z_j with a_j := mu(x_j), i.e. W1 z_j + W1[:, own] (mu(x_j) - a_j);
                # with the others' current actions, W1 z_j(x, mu(x)), the gradient through mu(x_j) only.
                w_own = module.critic[0].weight.narrow(1, *own)
                if cfg.actor_loss_others == "policy" and cfg.centralized_critic:
                    if J_pi is None:
                        J_pi = torch.cat(x + [p.detach() for p in pi], dim=-1)  # every agent's mu(x)
                    h_pi = _first_layer(module.critic[0], J_pi, cols) + F.linear(pi[j] - pi[j].detach(), w_own)
                else:
                    h_pi = h + F.linear(pi[j] - a[j], w_own)
                qs = [module.critic[1:](h)] + [_critic(c, J, cols) for c in module.critics()[1:]]
                q.append(torch.cat(qs, dim=-1).T)  # (n_critics, B)
                q_pi.append(module.critic[1:](h_pi).squeeze(-1))
                reg.append((pre[j] ** 2).mean())
            q, y, q_pi = torch.stack(q), torch.stack(y), torch.stack(q_pi)  # (n_agents, n_critics, B), (n_agents, B) x2
            critic_loss = F.mse_loss(q, y.unsqueeze(1).expand_as(q)) * q.shape[1]  # the sum of each critic's loss
            actor_loss = -q_pi.mean() + cfg.actor_regularization * torch.stack(reg).mean()
            self._losses[(pid, "critic")], self._losses[(pid, "actor")] = critic_loss, actor_loss
            if self._log_losses:
                self.metrics.log_dict(
                    {"critic_loss": critic_loss, "actor_loss": actor_loss, "q_mean": q.mean(), "target_mean": y.mean()},
                    key=pid,
                    window=1,
                )
            losses[pid] = critic_loss + actor_loss  # RLlib's total_loss log only; gradients come from _losses
        return losses

    @override(TorchLearner)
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

    @override(TorchLearner)
    def postprocess_gradients(self, gradients_dict):
        """RLlib's clipping, with global-norm clipping (the preset) done per optimizer in a few
        fused ops: ``coef = clip / max(norm + 1e-6, clip)``, each norm as RLlib computes it
        (per-tensor norms with inf mapped to 1e9, then their 2-norm)."""
        if not all(self.config.get_config_for_module(pid).grad_clip_by == "global_norm" for pid in self.module.keys()):
            return super().postprocess_gradients(gradients_dict)
        for pid in self.module.keys():
            cfg = self.config.get_config_for_module(pid)
            if not cfg.grad_clip:
                continue
            for name, optim in self.get_optimizers_for_module(pid):
                grads = [
                    g for g in self.filter_param_dict_for_optimizer(gradients_dict, optim).values() if g is not None
                ]
                if not grads:
                    continue
                norm = torch.stack(torch._foreach_norm(grads)).nan_to_num(neginf=-10e8, posinf=10e8).norm()
                norm = norm.nan_to_num(neginf=-10e8, posinf=10e8)
                torch._foreach_mul_(
                    grads, torch.clamp(cfg.grad_clip / torch.clamp(norm + 1e-6, min=cfg.grad_clip), max=1.0)
                )
                if self._log_losses:
                    self.metrics.log_value((pid, f"gradients_{name}_global_norm"), norm, window=1)
        return gradients_dict

    @override(TorchLearner)
    def apply_gradients(self, gradients_dict) -> None:
        """RLlib's, with one finiteness check for all gradients. A non-finite gradient (its loss
        turned NaN or inf) is an error naming the policies and optimizers: RLlib would set it to
        zero and go on counting updates that change nothing.

        Raises:
            FloatingPointError: if a gradient is not finite.
        """
        grads = list(gradients_dict.values())
        finite = torch.isfinite(torch.stack(torch._foreach_norm(grads)))
        if not bool(finite.all()):
            bad = {ref for ref, ok in zip(gradients_dict, finite.tolist()) if not ok}
            where = sorted(
                f"{pid} ({name})"
                for pid in self.module.keys()
                for name, optim in self.get_optimizers_for_module(pid)
                if bad & set(self.filter_param_dict_for_optimizer(gradients_dict, optim))
            )
            raise FloatingPointError(
                f"DAMA-DDPG: non-finite gradients (the loss turned NaN or inf) for {', '.join(where)}; the run "
                "stops rather than train on them: check learning rates, reward scale and gumbel_tau"
            )
        if self._lr_scheduler_classes is not None:
            return super().apply_gradients(gradients_dict)
        for ref, g in gradients_dict.items():
            self._params[ref].grad = g
        for pid in self.module.keys():
            for _, optim in self.get_optimizers_for_module(pid):
                optim.step()

    def joint_update(self, batches: list, *, timesteps: dict) -> dict:
        """``len(batches)`` joint updates of every trained policy, back to back; returns the reduced
        metrics, as ``Learner.update`` does. Each batch maps policy id -> column -> array
        ``(B, agents of the policy, ...)`` (a :class:`JointReplayBuffer` sample). Per update:
        learning-rate schedules, forward, losses, per-optimizer gradients, clipping, optimizer steps,
        soft target updates; the losses and gradient norms are logged for the last update."""
        modules = {pid: m.unwrapped() for pid, m in self.module._rl_modules.items()}
        for m in modules.values():
            m.train()  # what RLlib's forward_train does first, once here
        for k, batch in enumerate(batches):
            self._log_losses = k == len(batches) - 1
            tensors = self.batch_tensors(batch)
            self.before_gradient_based_update(timesteps=timesteps)
            fwd = {pid: modules[pid]._forward_train(b) for pid, b in tensors.items()}
            loss_per_module = self.compute_losses(fwd_out=fwd, batch=tensors)
            self.apply_gradients(self.postprocess_gradients(self.compute_gradients(loss_per_module)))
            self.after_gradient_based_update(timesteps=timesteps)
        self._log_losses = True
        n = len(next(iter(tensors.values()))[Columns.OBS]) * len(batches)
        for pid in loss_per_module:
            self.metrics.log_value((pid, NUM_MODULE_STEPS_TRAINED), n, reduce="sum")
            self.metrics.log_value((pid, NUM_MODULE_STEPS_TRAINED_LIFETIME), n, reduce="lifetime_sum")
        self.metrics.log_value((ALL_MODULES, NUM_ENV_STEPS_TRAINED), n, reduce="sum")
        self.metrics.log_value((ALL_MODULES, NUM_ENV_STEPS_TRAINED_LIFETIME), n, reduce="lifetime_sum")
        return self.metrics.reduce()

    def batch_tensors(self, batch) -> dict:
        """policy id -> column -> tensor on the learner's device (``self._device``: a GPU with
        ``learners(num_gpus_per_learner=1)``), from a joint batch of arrays."""
        return {
            pid: {col: torch.from_numpy(np.asarray(v)).to(self._device) for col, v in cols.items()}
            for pid, cols in _policy_batches(batch).items()
        }

    @torch.no_grad()
    @override(TorchLearner)
    def after_gradient_based_update(self, *, timesteps):
        super().after_gradient_based_update(timesteps=timesteps)
        for pid, module in self.module._rl_modules.items():
            if not self.should_module_be_updated(pid):
                continue  # a frozen policy (not in policies_to_train) keeps its target networks too
            tau = self.config.get_config_for_module(pid).tau
            for main, target in module.unwrapped().get_target_network_pairs():
                # theta' <- tau * theta + (1 - tau) * theta'
                torch._foreach_lerp_(list(target.parameters()), list(main.parameters()), tau)


class _Columns:
    """Which columns of the joint input J make a critic's input z = J[:, cols]. A centralized
    critic's z is a permutation of J, applied to the first layer's weight columns instead
    (``W1 z = W1[:, inverse] J``: a (hidden, D) gather, not a (B, D) one)."""

    def __init__(self, cols: list[int], width: int, device: torch.device):
        self.cols = torch.tensor(cols, device=device)
        self.inverse = torch.argsort(self.cols) if len(cols) == width else None


def _first_layer(linear: torch.nn.Linear, J: torch.Tensor, cols: _Columns) -> torch.Tensor:
    """``linear(J[:, cols])``."""
    if cols.inverse is not None:
        return F.linear(J, linear.weight.index_select(1, cols.inverse), linear.bias)
    return linear(J.index_select(1, cols.cols))


def _critic(critic: torch.nn.Sequential, J: torch.Tensor, cols: _Columns) -> torch.Tensor:
    """``critic(J[:, cols])``: (B, 1)."""
    return critic[1:](_first_layer(critic[0], J, cols))


def _policy_batches(batch) -> dict:
    """policy id -> column -> array, from a MultiAgentBatch or such a dict."""
    return {pid: dict(b) for pid, b in getattr(batch, "policy_batches", batch).items()}
