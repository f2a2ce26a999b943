"""DAMA-DDPG: joint replay alignment, the losses and their gradients, TD3's twin critics and target
smoothing, learning-rate schedules, Gumbel path, target updates, network sizes of every variant, checkpoints,
remote runners, Tune, validation errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from ray.rllib.core.columns import Columns

from rllib_damarl import with_delays
from rllib_damarl.algorithms.dama_ddpg import DAMADDPG, DAMADDPGConfig
from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import PI_ACTION
from tests.probe_env import ProbeEnv, encode

pytestmark = pytest.mark.ray

PROBE_KINDS = {"a": ("box", 2), "b": ("discrete", 3), "c": ("box", 1)}


def small(config: DAMADDPGConfig, **training) -> DAMADDPGConfig:
    return (
        config.env_runners(num_env_runners=0, num_envs_per_env_runner=2, rollout_fragment_length=10)
        .training(
            **{
                "train_batch_size_per_learner": 32,
                "num_steps_sampled_before_learning_starts": 40,
                "env_steps_per_update": 10,
                "replay_buffer_capacity": 2000,
                **training,
            }
        )
        .reporting(min_sample_timesteps_per_iteration=60)
        .debugging(seed=0)
    )


def probe_config(**training):
    cfg = (
        DAMADDPGConfig()
        .environment(ProbeEnv, env_config={"kinds": PROBE_KINDS, "horizon": 7})
        .multi_agent(policies={"pa", "pb", "pc"}, policy_mapping_fn=lambda aid, *a, **k: "p" + aid)
    )
    return small(cfg, **training)


def stop_config(**training):
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/stop_on_target", env_config={"num_agents": 2, "max_steps": 8})
        .multi_agent(policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    return small(cfg, **training)


def discrete_speaker_config() -> DAMADDPGConfig:
    """Speaker-listener with a Discrete speaker and a Box listener."""
    return (
        DAMADDPGConfig()
        .environment("damarl/mpe_speaker_listener", env_config={"continuous_actions": {"speaker_0": False}})
        .multi_agent(policies={"speaker_0", "listener_0"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )


def tensor_batch(ma_batch):
    return {
        pid: {k: torch.as_tensor(np.asarray(v)) for k, v in sb.items()} for pid, sb in ma_batch.policy_batches.items()
    }


def test_joint_replay_rows_are_the_same_env_step(ray_session):
    algo = probe_config().build_algo()
    try:
        for _ in range(3):
            algo.train()
        buf = algo.replay_buffer
        assert len(buf) > 100
        batch = buf.sample(256).policy_batches
        t = {pid: batch[pid][Columns.OBS][:, 0, 0] for pid in batch}
        np.testing.assert_array_equal(t["pa"], t["pb"])
        np.testing.assert_array_equal(t["pa"], t["pc"])
        for pid, aid in (("pa", "a"), ("pb", "b"), ("pc", "c")):
            b = batch[pid]
            np.testing.assert_array_equal(b[Columns.NEXT_OBS][:, 0, 0], b[Columns.OBS][:, 0, 0] + 1)
            space = ProbeEnv({"kinds": PROBE_KINDS}).action_spaces[aid]
            enc = np.stack([encode(space, x) for x in b[Columns.ACTIONS][:, 0]])
            # Undelayed: the next observation reports the action just taken; reward 10*(t+1) + sum(enc).
            np.testing.assert_allclose(b[Columns.NEXT_OBS][:, 0, 1:], np.clip(enc, -1, 1), atol=1e-6)
            np.testing.assert_allclose(
                b[Columns.REWARDS][:, 0], 10 * (b[Columns.OBS][:, 0, 0] + 1) + np.clip(enc, -1, 1).sum(-1), rtol=1e-5
            )
        assert 6 in set(t["pa"].tolist())  # the last (truncated) transition of an episode is kept
    finally:
        algo.stop()


def test_joint_replay_buffer_wraps_around_its_capacity():
    from ray.rllib.env.multi_agent_episode import MultiAgentEpisode

    from rllib_damarl.algorithms.dama_ddpg.joint_replay_buffer import JointReplayBuffer

    def episode(start, length):
        ep = MultiAgentEpisode(agent_module_ids={"a": "p"})
        ep.add_env_reset(observations={"a": np.array([start], np.float32)})
        for t in range(start, start + length):
            ep.add_env_step(
                observations={"a": np.array([t + 1], np.float32)},
                actions={"a": np.array([t], np.float32)},
                rewards={"a": float(t)},
            )
        return ep

    buf = JointReplayBuffer(5, {"p": ["a"]}, seed=0)
    buf.add([episode(0, 3), episode(100, 4)])
    assert len(buf) == 5 and buf.pos == 2
    obs = sorted(buf.data["p"][Columns.OBS][:, 0, 0].tolist())
    assert obs == [2.0, 100.0, 101.0, 102.0, 103.0]
    np.testing.assert_array_equal(buf.data["p"][Columns.NEXT_OBS][:, 0, 0], buf.data["p"][Columns.OBS][:, 0, 0] + 1)
    state = buf.get_state()
    other = JointReplayBuffer(5, {"p": ["a"]})
    other.set_state(state)
    np.testing.assert_array_equal(other.sample(8)["p"][Columns.OBS], buf.sample(8)["p"][Columns.OBS])


def reference_losses(module_of, batch, agents, gamma, reg, view=None, others="replay"):
    """The paper's losses written out by hand for a 1:1 game with a centralized critic (that sees
    ``view[i]`` besides agent i, if given; every agent otherwise); in the actor loss the other agents
    act as replayed (``others="replay"``) or by their current policies (``"policy"``)."""
    out = {}
    x = {a: batch[a][Columns.OBS][:, 0].float() for a in agents}
    x2 = {a: batch[a][Columns.NEXT_OBS][:, 0].float() for a in agents}
    act = {a: batch[a][Columns.ACTIONS][:, 0].float() for a in agents}
    with torch.no_grad():
        nxt = {a: module_of[a].squash(module_of[a].target_actor(x2[a])) for a in agents}
    for i in agents:
        order = [i] + [j for j in agents if j != i and (view is None or j in view[i])]
        m = module_of[i]
        with torch.no_grad():
            y = batch[i][Columns.REWARDS][:, 0] + gamma * (
                1 - batch[i][Columns.TERMINATEDS][:, 0].float()
            ) * m.target_critic(torch.cat([x2[j] for j in order] + [nxt[j] for j in order], -1)).squeeze(-1)
        q = m.critic(torch.cat([x[j] for j in order] + [act[j] for j in order], -1)).squeeze(-1)
        pre = m.actor(x[i])
        own = m.squash(pre)
        with torch.no_grad():
            other = act if others == "replay" else {j: module_of[j].squash(module_of[j].actor(x[j])) for j in agents}
        q_pi = m.critic(torch.cat([x[j] for j in order] + [own if j == i else other[j] for j in order], -1)).squeeze(-1)
        out[i] = (((q - y) ** 2).mean(), -q_pi.mean() + reg * (pre**2).mean())
    return out


def trained_gradients(algo):
    """Trains briefly, then returns (learner, batch, gradients) of one joint loss evaluation."""
    for _ in range(2):
        algo.train()
    learner = algo.learner_group._learner
    batch = tensor_batch(algo.replay_buffer.sample(64))
    fwd = learner.module.forward_train(batch)
    return learner, batch, learner.compute_gradients(learner.compute_losses(fwd_out=fwd, batch=batch))


def test_each_optimizer_gets_the_gradient_of_its_own_loss_only(ray_session):
    algo = stop_config().build_algo()
    try:
        agents = ["agent_0", "agent_1"]
        learner = algo.learner_group._learner
        modules = {a: learner.module[a].unwrapped() for a in agents}
        learner, batch, grads = trained_gradients(algo)
        ref = reference_losses(modules, batch, agents, gamma=0.95, reg=1e-3)
        for a in agents:
            critic_loss, actor_loss = ref[a]
            critic_params = list(modules[a].critic.parameters())
            actor_params = list(modules[a].actor.parameters())
            want_c = torch.autograd.grad(critic_loss, critic_params, retain_graph=True)
            want_a = torch.autograd.grad(actor_loss, actor_params, retain_graph=True)
            for p, g in zip(critic_params, want_c):
                torch.testing.assert_close(grads[learner.get_param_ref(p)], g, rtol=1e-4, atol=1e-6)
            for p, g in zip(actor_params, want_a):
                torch.testing.assert_close(grads[learner.get_param_ref(p)], g, rtol=1e-4, atol=1e-6)
            # The actor loss does reach the critic's weights through Q - so a leak would show above.
            leak = torch.autograd.grad(actor_loss, critic_params, retain_graph=True)
            assert max(float(g.abs().max()) for g in leak) > 1e-6
    finally:
        algo.stop()


def test_actor_loss_with_the_other_agents_current_actions(ray_session):
    """actor_loss_others="policy": the actor ascends Q with every other agent at its current greedy
    action (the hand-written loss), which differs from the replayed actions' gradient; the critic's
    gradient is unchanged."""
    algo = stop_config(actor_loss_others="policy").build_algo()
    try:
        agents = ["agent_0", "agent_1"]
        learner = algo.learner_group._learner
        modules = {a: learner.module[a].unwrapped() for a in agents}
        learner, batch, grads = trained_gradients(algo)
        ref = reference_losses(modules, batch, agents, gamma=0.95, reg=1e-3, others="policy")
        replayed = reference_losses(modules, batch, agents, gamma=0.95, reg=1e-3)
        for a in agents:
            for loss, net in zip(ref[a], (modules[a].critic, modules[a].actor)):
                params = list(net.parameters())
                for p, g in zip(params, torch.autograd.grad(loss, params, retain_graph=True)):
                    torch.testing.assert_close(grads[learner.get_param_ref(p)], g, rtol=1e-4, atol=1e-6)
            params = list(modules[a].actor.parameters())
            other = torch.autograd.grad(replayed[a][1], params, retain_graph=True)
            assert max(float((grads[learner.get_param_ref(p)] - g).abs().max()) for p, g in zip(params, other)) > 1e-5
    finally:
        algo.stop()


def test_a_critic_over_some_policies_sees_their_agents_only(ray_session):
    """critic_policies: agent_0's and agent_1's critics see agents 0 and 1, agent_2's (an override
    back to the default) every agent; the gradients are those of the hand-written losses."""
    agents = ["agent_0", "agent_1", "agent_2"]
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies=set(agents), policy_mapping_fn=lambda aid, *a, **k: aid)
        .rl_module(algorithm_config_overrides_per_module={"agent_2": DAMADDPGConfig.overrides(critic_policies=None)})
    )
    algo = with_delays(small(cfg, critic_policies=["agent_0", "agent_1"]), action_delay=1).build_algo()
    try:
        learner = algo.learner_group._learner
        modules = {a: learner.module[a].unwrapped() for a in agents}
        x = 18 + 5
        assert [modules[a].critic[0].in_features for a in agents] == [2 * (x + 5), 2 * (x + 5), 3 * (x + 5)]
        learner, batch, grads = trained_gradients(algo)
        view = {"agent_0": ["agent_1"], "agent_1": ["agent_0"], "agent_2": ["agent_0", "agent_1"]}
        ref = reference_losses(modules, batch, agents, gamma=0.95, reg=1e-3, view=view)
        for a in agents:
            for loss, net in zip(ref[a], (modules[a].critic, modules[a].actor)):
                params = list(net.parameters())
                for p, g in zip(params, torch.autograd.grad(loss, params, retain_graph=True)):
                    torch.testing.assert_close(grads[learner.get_param_ref(p)], g, rtol=1e-4, atol=1e-6)
    finally:
        algo.stop()


def test_actor_loss_leaves_critic_weights_untouched(ray_session):
    """Apply only the actor optimizers' gradients: no critic weight may move."""
    algo = stop_config().build_algo()
    try:
        learner, _, grads = trained_gradients(algo)
        before = {
            a: [p.detach().clone() for p in learner.module[a].unwrapped().critic.parameters()]
            for a in ("agent_0", "agent_1")
        }
        for a in before:
            for name, optim in learner.get_optimizers_for_module(a):
                if name == "actor":
                    for ref, p in learner.filter_param_dict_for_optimizer(learner._params, optim).items():
                        p.grad = grads[ref]
                    optim.step()
            for p, q in zip(before[a], learner.module[a].unwrapped().critic.parameters()):
                torch.testing.assert_close(p, q.detach(), rtol=0, atol=0)
    finally:
        algo.stop()


def test_soft_target_update_math(ray_session):
    algo = stop_config(tau=0.25).build_algo()
    try:
        algo.train()
        learner = algo.learner_group._learner
        m = learner.module["agent_0"].unwrapped()
        target_before = [p.detach().clone() for p in m.target_critic.parameters()]
        learner.update(batch=algo.replay_buffer.sample(32), timesteps={"num_env_steps_sampled_lifetime": 100})
        for main, tgt, old in zip(m.critic.parameters(), m.target_critic.parameters(), target_before):
            torch.testing.assert_close(tgt.detach(), 0.25 * main.detach() + 0.75 * old, rtol=1e-5, atol=1e-6)
    finally:
        algo.stop()


def test_twin_critics_and_target_policy_smoothing(ray_session):
    """TD3's additions written out by hand: noisy clipped target actions, the smaller target critic,
    both critics regressed on it, the actor ascending the first; soft updates cover both."""
    sigma, clip = 0.3, 0.2
    algo = stop_config(twin_q=True, target_action_noise=sigma, target_action_noise_clip=clip).build_algo()
    try:
        agents = ["agent_0", "agent_1"]
        for _ in range(2):
            algo.train()
        learner = algo.learner_group._learner
        m = {a: learner.module[a].unwrapped() for a in agents}
        assert len(m["agent_0"].get_target_network_pairs()) == 3
        batch = tensor_batch(algo.replay_buffer.sample(64))
        rng_states = {a: m[a].target_noise_rng.get_state() for a in agents}
        learner.compute_losses(fwd_out=learner.module.forward_train(batch), batch=batch)
        got = {a: (learner._losses[(a, "critic")], learner._losses[(a, "actor")]) for a in agents}
        learner._losses.clear()

        x = {a: batch[a][Columns.OBS][:, 0].float() for a in agents}
        x2 = {a: batch[a][Columns.NEXT_OBS][:, 0].float() for a in agents}
        act = {a: batch[a][Columns.ACTIONS][:, 0].float() for a in agents}
        nxt = {}
        with torch.no_grad():
            for a in agents:
                mod, half = m[a], 0.5 * (m[a].action_high - m[a].action_low)
                clean = mod.squash(mod.target_actor(batch[a][Columns.NEXT_OBS].float()))
                mod.target_noise_rng.set_state(rng_states[a])
                noise = sigma * half * torch.randn(clean.shape, generator=mod.target_noise_rng)
                assert (noise.abs() > clip * half).any()  # the clip below is exercised
                noisy = torch.clamp(
                    clean + torch.clamp(noise, -clip * half, clip * half), mod.action_low, mod.action_high
                )
                assert not torch.equal(noisy, clean) and ((noisy - clean).abs() <= clip * half + 1e-6).all()
                nxt[a] = noisy[:, 0]
        for i in agents:
            order = [i] + [j for j in agents if j != i]
            mod = m[i]
            with torch.no_grad():
                z2 = torch.cat([x2[j] for j in order] + [nxt[j] for j in order], -1)
                q_next = torch.min(mod.target_critic(z2), mod.target_critic_2(z2)).squeeze(-1)
                y = batch[i][Columns.REWARDS][:, 0] + 0.95 * (1 - batch[i][Columns.TERMINATEDS][:, 0].float()) * q_next
            z = torch.cat([x[j] for j in order] + [act[j] for j in order], -1)
            critic_loss = ((mod.critic(z).squeeze(-1) - y) ** 2).mean() + (
                (mod.critic_2(z).squeeze(-1) - y) ** 2
            ).mean()
            pre = mod.actor(x[i])
            z_pi = torch.cat([x[j] for j in order] + [mod.squash(pre) if j == i else act[j] for j in order], -1)
            actor_loss = -mod.critic(z_pi).mean() + 1e-3 * (pre**2).mean()
            torch.testing.assert_close(got[i][0], critic_loss, rtol=1e-5, atol=1e-7)
            torch.testing.assert_close(got[i][1], actor_loss, rtol=1e-5, atol=1e-7)
        # The critic optimizer trains both critics; inference-only modules (env runners) hold neither.
        ((name, optim),) = [(n, o) for n, o in learner.get_optimizers_for_module("agent_0") if n == "critic"]
        assert len(optim.param_groups[0]["params"]) == 2 * len(list(m["agent_0"].critic.parameters()))
        runner_module = algo.env_runner.module["agent_0"]
        assert not hasattr(runner_module, "critic_2") and not hasattr(runner_module, "target_critic_2")
    finally:
        algo.stop()


def test_target_policy_smoothing_needs_box_actions(ray_session):
    with pytest.raises(ValueError, match="target_action_noise .* needs Box actions"):
        small(discrete_speaker_config(), target_action_noise=0.1).build_algo()


def test_learning_rate_schedules(ray_session):
    """actor_lr / critic_lr schedules (RLlib's [[t, lr], ...]) follow the sampled env steps."""
    algo = stop_config(actor_lr=[[0, 0.01], [400, 0.001]], critic_lr=[[0, 0.02], [400, 0.002]]).build_algo()
    try:
        for _ in range(8):
            result = algo.train()
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] >= 400
        learner = algo.learner_group._learner
        lrs = {name: optim.param_groups[0]["lr"] for name, optim in learner.get_optimizers_for_module("agent_0")}
        assert lrs == pytest.approx({"actor": 0.001, "critic": 0.002})
    finally:
        algo.stop()


def test_gumbel_path_for_discrete_actions(ray_session):
    algo = small(discrete_speaker_config()).build_algo()
    try:
        algo.train()
        algo.train()
        learner = algo.learner_group._learner
        speaker = learner.module["speaker_0"].unwrapped()
        obs = torch.randn(16, 3)
        explore = speaker.forward_exploration({Columns.OBS: obs})[Columns.ACTIONS]
        assert explore.dtype == torch.int64 and set(explore.tolist()) <= {0, 1, 2}
        greedy = speaker.forward_inference({Columns.OBS: obs})[Columns.ACTIONS]
        assert torch.equal(greedy, speaker.actor(obs).argmax(-1))
        out = speaker.forward_train({Columns.OBS: obs, Columns.NEXT_OBS: obs})
        onehot = out[PI_ACTION]
        assert torch.equal(onehot.sum(-1), torch.ones(16)) and set(onehot.flatten().tolist()) <= {0.0, 1.0}
        (onehot * torch.arange(3.0)).sum().backward()  # straight-through: gradients reach the logits
        assert speaker.actor[0].weight.grad.abs().sum() > 0
        # The critic sees one-hot speaker actions: listener critic input = 3 + 11 + 3 + 5.
        assert learner.module["listener_0"].unwrapped().critic[0].in_features == 3 + 11 + 3 + 5
        # Replay holds integer speaker actions.
        acts = algo.replay_buffer.sample(8)["speaker_0"][Columns.ACTIONS]
        assert np.issubdtype(acts.dtype, np.integer)
    finally:
        algo.stop()


@pytest.mark.parametrize("centralized,aware", [(True, True), (True, False), (False, True), (False, False)])
def test_network_input_sizes_of_the_four_variants(ray_session, centralized, aware):
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    cfg = with_delays(small(cfg, centralized_critic=centralized), action_delay=2, aware=aware)
    algo = cfg.build_algo()
    try:
        x = 18 + (10 if aware else 0)
        m = algo.learner_group._learner.module["agent_1"].unwrapped()
        assert m.actor[0].in_features == x
        assert m.critic[0].in_features == (3 * (x + 5) if centralized else x + 5)
        runner_module = algo.env_runner.module["agent_1"]
        assert runner_module.actor[0].in_features == x and not hasattr(runner_module, "critic")
        algo.train()
    finally:
        algo.stop()


def tag_mixed_config(num_env_runners=0):
    """Three predators on one shared DAMA policy (0.4 s delay), a DDPG prey (undelayed, dt 0.2 s)."""
    cfg = (
        DAMADDPGConfig()
        .environment("damarl/mpe_tag", env_config={"dt": 0.2})
        .multi_agent(
            policies={"predator", "prey"},
            policy_mapping_fn=lambda aid, *a, **k: "predator" if aid.startswith("adversary") else "prey",
        )
        .rl_module(algorithm_config_overrides_per_module={"prey": DAMADDPGConfig.overrides(centralized_critic=False)})
    )
    cfg = small(cfg).env_runners(num_env_runners=num_env_runners)
    return with_delays(cfg, action_delay_s={"predator": 0.4}, aware={"prey": False})


def test_mixed_per_policy_variants_and_parameter_sharing(ray_session):
    algo = tag_mixed_config().build_algo()
    try:
        learner = algo.learner_group._learner
        pred, prey = learner.module["predator"].unwrapped(), learner.module["prey"].unwrapped()
        assert pred.actor[0].in_features == 16 + 2 * 5
        assert pred.critic[0].in_features == 3 * (26 + 5) + (14 + 5)
        assert prey.actor[0].in_features == 14 and prey.critic[0].in_features == 14 + 5
        result = algo.train()
        result = algo.train()
        batch = algo.replay_buffer.sample(4)
        assert batch["predator"][Columns.OBS].shape == (4, 3, 26)  # all three predators' rows
        assert batch["prey"][Columns.OBS].shape == (4, 1, 14)
        assert {"critic_loss", "actor_loss", "q_mean"} <= set(result["learners"]["predator"])
        assert result["replay_buffer_size"] > 0
    finally:
        algo.stop()


def test_checkpoint_round_trip_continues_training(ray_session, tmp_path):
    algo = stop_config(store_buffer_in_checkpoints=True).build_algo()
    try:
        for _ in range(2):
            algo.train()
        algo.save_to_path(str(tmp_path))
        weights = {
            k: v.clone() for k, v in algo.learner_group._learner.module["agent_0"].unwrapped().state_dict().items()
        }
        size = len(algo.replay_buffer)
    finally:
        algo.stop()
    restored = DAMADDPG.from_checkpoint(str(tmp_path))
    try:
        m = restored.learner_group._learner.module["agent_0"].unwrapped()
        for k, v in m.state_dict().items():
            torch.testing.assert_close(v, weights[k], rtol=0, atol=0)
        assert len(restored.replay_buffer) == size
        assert restored.training_iteration == 2
        result = restored.train()
        assert result["training_iteration"] == 3
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] > size
    finally:
        restored.stop()


def test_remote_env_runner_with_vectorised_envs(ray_session):
    algo = tag_mixed_config(num_env_runners=1).build_algo()
    try:
        for _ in range(3):
            result = algo.train()
        assert result["num_joint_updates_lifetime"] > 0
        assert np.isfinite(result["learners"]["predator"]["critic_loss"])
    finally:
        algo.stop()


def test_greedy_evaluation(ray_session):
    cfg = stop_config().evaluation(
        evaluation_interval=1,
        evaluation_duration=4,
        evaluation_duration_unit="episodes",
        evaluation_config=DAMADDPGConfig.overrides(explore=False),
    )
    algo = cfg.build_algo()
    try:
        result = algo.train()
        assert np.isfinite(result["evaluation"]["env_runners"]["episode_return_mean"])
    finally:
        algo.stop()


def test_evaluate_without_an_interval_is_greedy_and_leaves_training_alone(ray_session):
    """algo.evaluate() with no evaluation_interval runs on evaluation EnvRunners with the
    evaluation_config, never on the training runner (whose exploration stream stays untouched)."""
    cfg = stop_config(exploration_initial_scale=0.5).evaluation(
        evaluation_duration=3,
        evaluation_duration_unit="episodes",
        evaluation_config=DAMADDPGConfig.overrides(explore=False),
    )
    algo = cfg.build_algo()
    try:
        algo.train()
        training_noise = {m: algo.env_runner.module[m].noise_rng.get_state() for m in ("agent_0", "agent_1")}
        result = algo.evaluate()
        assert algo.eval_env_runner_group is not None
        assert result["env_runners"]["num_episodes"] >= 3
        for m, state in training_noise.items():
            assert torch.equal(algo.env_runner.module[m].noise_rng.get_state(), state)
    finally:
        algo.stop()


def test_tune_grid_search_over_delays(ray_session, tmp_path):
    from ray import tune

    cfg = with_delays(stop_config(), action_delay=tune.grid_search([0, 2]))
    results = tune.Tuner(
        DAMADDPG,
        param_space=cfg,
        run_config=tune.RunConfig(stop={"training_iteration": 2}, storage_path=str(tmp_path), verbose=0),
    ).fit()
    assert not results.errors
    assert sorted(r.config["env_config"]["delays"]["action_delay"] for r in results) == [0, 2]


def test_zero_delay_dama_and_ma_are_the_same_run(ray_session):
    returns = []
    for aware in (True, False):
        algo = with_delays(stop_config(), action_delay=0, aware=aware).build_algo()
        try:
            for _ in range(3):
                r = algo.train()
            returns.append((r["env_runners"]["episode_return_mean"], r["learners"]["agent_0"]["critic_loss"]))
        finally:
            algo.stop()
    assert returns[0] == returns[1]


def test_policies_are_kept_sorted_so_a_seed_builds_the_same_weights():
    """A set of policy ids iterates in a per-process hash order; modules are built in
    config.policies order from the seeded RNG, so the config sorts them."""
    cfg = DAMADDPGConfig().multi_agent(policies={"pc", "pa", "pb"}, policy_mapping_fn=lambda aid, *a, **k: "p" + aid)
    assert list(cfg.policies) == ["pa", "pb", "pc"]
    assert list(DAMADDPGConfig().multi_agent(policies=["z", "a"]).policies) == ["a", "z"]


def test_exploration_noise_is_each_policys_own_stream(ray_session):
    """Exploration draws from the module's own generator: draws from torch's global RNG in between
    (evaluation, other code) change nothing, and each policy has its own stream."""
    algo = stop_config(exploration_initial_scale=0.5, exploration_final_scale=0.5).build_algo()
    try:
        modules = algo.env_runner.module
        m = modules["agent_0"]
        batch = {Columns.OBS: torch.zeros(5, *m.observation_space.shape)}
        state = m.noise_rng.get_state()
        first = m.forward_exploration(batch, t=0)[Columns.ACTIONS]
        m.noise_rng.set_state(state)
        torch.randn(1000)
        again = m.forward_exploration(batch, t=0)[Columns.ACTIONS]
        torch.testing.assert_close(first, again)
        assert not torch.equal(first, m.forward_inference(batch)[Columns.ACTIONS])  # it did explore
        assert modules["agent_0"].noise_rng.initial_seed() != modules["agent_1"].noise_rng.initial_seed()
    finally:
        algo.stop()


def test_validation_errors():
    base = (
        DAMADDPGConfig()
        .environment("damarl/mpe_spread")
        .multi_agent(policies={"agent_0", "agent_1", "agent_2"}, policy_mapping_fn=lambda aid, *a, **k: aid)
    )
    with pytest.raises(ValueError, match=r"maps agent 'agent_2' to 'agent_2', which is not in config.policies"):
        DAMADDPGConfig().environment("damarl/mpe_spread").multi_agent(
            policies={"agent_0", "agent_1"}, policy_mapping_fn=lambda aid, *a, **k: aid
        ).validate()
    with pytest.raises(ValueError, match=r"policy_mapping_fn failed for agent 'agent_0' with episode=None"):
        base.copy(copy_frozen=False).multi_agent(
            policy_mapping_fn=lambda aid, episode, **kw: episode.module_for(aid)
        ).validate()
    with pytest.raises(ValueError, match=r"policies \['ghost'\] have no agents"):
        DAMADDPGConfig().environment("damarl/mpe_spread").multi_agent(
            policies={"agent_0", "agent_1", "agent_2", "ghost"}, policy_mapping_fn=lambda aid, *a, **k: aid
        ).validate()
    with pytest.raises(ValueError, match=r"tau must be a number > 0 and <= 1, got 0"):
        base.copy(copy_frozen=False).training(tau=0).validate()
    with pytest.raises(ValueError, match="minibatch_size"):
        base.copy(copy_frozen=False).training(minibatch_size=32).validate()
    with pytest.raises(ValueError, match="replay_buffer_capacity"):
        base.copy(copy_frozen=False).training(replay_buffer_capacity=10).validate()
    with pytest.raises(ValueError, match="twin_q must be True or False"):
        base.copy(copy_frozen=False).training(twin_q="yes").validate()
    with pytest.raises(ValueError, match=r"target_action_noise must be a number >= 0, got -0.1"):
        base.copy(copy_frozen=False).training(target_action_noise=-0.1).validate()
    with pytest.raises(ValueError, match=r"target_action_noise_clip must be a number > 0, got 0"):
        base.copy(copy_frozen=False).training(target_action_noise_clip=0).validate()
    team = (
        DAMADDPGConfig()
        .environment("damarl/mpe_tag")
        .multi_agent(
            policies={"predator", "prey"},
            policy_mapping_fn=lambda aid, *a, **k: "predator" if aid.startswith("adversary") else "prey",
        )
    )
    with pytest.raises(ValueError, match=r"share policy 'predator' but have different delays"):
        with_delays(team, action_delay={"adversary_0": 1, "adversary_1": 2})
    with pytest.raises(ValueError, match=r"agent 'speaker_0'.*Discrete actions cannot be blended"):
        with_delays(discrete_speaker_config(), action_delay=1.5)


def test_the_joint_update_takes_its_device_from_the_learner(ray_session):
    """One code path for CPU and GPU learners: the batch tensors and the joint input's column indices
    are made on ``learner._device`` (here PyTorch's data-less "meta" device stands in for a GPU), the
    noise streams are CPU generators whose draws move to the tensor's device (the same numbers on
    every device), and a checkpoint's state holds arrays only, no device-bound tensors."""
    from rllib_damarl.algorithms.dama_ddpg.torch.dama_ddpg_torch_rl_module import _exponential, _gaussian

    algo = probe_config(twin_q=True).build_algo()
    try:
        algo.train()
        learner = algo.learner_group._learner
        assert learner._device == torch.device("cpu")  # learners(num_gpus_per_learner=0)
        batch = algo.replay_buffer.sample_columns(8)
        learner._device = torch.device("meta")
        tensors = learner.batch_tensors(batch)
        assert {t.device.type for cols in tensors.values() for t in cols.values()} == {"meta"}
        columns = learner._critic_input_columns()
        assert {c.cols.device.type for c, _ in columns.values()} == {"meta"}
        assert {c.inverse.device.type for c, _ in columns.values() if c.inverse is not None} == {"meta"}
        learner._device = torch.device("cpu")
        like = torch.empty(4, 3, device="meta")
        for draw, reference in (
            (_gaussian, lambda g: torch.randn((4, 3), generator=g)),
            (_exponential, lambda g: torch.empty(4, 3).exponential_(generator=g)),
        ):
            assert draw(like, torch.Generator().manual_seed(1)).device.type == "meta"
            torch.testing.assert_close(
                draw(torch.empty(4, 3), torch.Generator().manual_seed(1)), reference(torch.Generator().manual_seed(1))
            )

        def tensors_in(tree, path=()):
            if isinstance(tree, torch.Tensor):
                yield "/".join(map(str, path))
            elif isinstance(tree, dict):
                for k, v in tree.items():
                    yield from tensors_in(v, path + (k,))
            elif isinstance(tree, (list, tuple)):
                for i, v in enumerate(tree):
                    yield from tensors_in(v, path + (i,))

        assert list(tensors_in(algo.get_state())) == []
    finally:
        algo.stop()
