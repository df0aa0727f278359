"""The trainer as a whole: jit behaviour, vmap over seeds and hyperparameters, determinism, learning."""
import jax
import numpy as np
import pytest

import envs
from envs.two_state import state_marginal
from smm_jax import default_config, make_train, override, stack

TINY = {"train.total_env_steps": 3000, "train.steps_per_epoch": 500, "train.learning_starts": 500,
        "train.num_envs": 4, "train.batch_size": 32, "train.updates_per_env_step": 0.25,
        "sac.hidden": (16, 16), "smm.disc_hidden": (16, 16), "smm.num_skills": 2}


@pytest.fixture(scope="module")
def tiny():
    cfg = override(default_config("two_state"), TINY)
    return cfg, make_train(cfg, envs.make("two_state"))


@pytest.fixture(scope="module")
def tiny_runs(tiny):
    _, train = tiny
    keys = jax.random.split(jax.random.key(0), 2)
    f = jax.jit(train)
    alone = [f(k)[1] for k in keys]
    together = jax.jit(jax.vmap(train))(keys)[1]
    return alone, together


def _close(a, b, **kw):
    for k in a:
        np.testing.assert_allclose(np.asarray(a[k], float), np.asarray(b[k], float), err_msg=k, **kw)


@pytest.mark.parametrize("name", ["point_star", "ant_star", "fetch_table", "two_state", "bandit"])
def test_defaults_are_the_protocol(name):
    """docs/protocol.md's settings for every env: one update per env step, SAC v1 with alpha fixed at
    1, tau 0.005, lr 3e-4, gamma 0.99, batch 128, warm-up by the untrained policy, time limits that
    end the return, q and d on s, the paper's reward scales and coefficients."""
    cfg = default_config(name)
    t, s, c = cfg.train, cfg.sac, cfg.smm
    assert t.updates_per_env_step == 1.0 and t.batch_size == 128 and t.learning_starts == 1000
    assert t.warmup_actions == "policy" and not t.bootstrap_time_limit
    assert s.variant == "v1" and not s.learn_alpha and s.init_alpha == 1.0 and s.action_entropy
    assert (s.tau, s.learning_rate, s.discount, s.policy_reg) == (0.005, 3e-4, 0.99, 1e-3)
    assert (c.state_entropy_coeff, c.latent_conditional_entropy_coeff, c.latent_entropy_coeff,
            c.rl_coeff) == (1.0,) * 4
    assert c.reward_state == "s" and not c.released_code_sign
    scale = {"point_star": 10.0, "ant_star": 25.0}
    if name in scale:
        assert c.reward_scale == scale[name] and s.hidden == (300, 300) and cfg.density.bin_width == 1.0
    env = envs.make(name)
    if name == "point_star":
        assert env.dynamics == "box2d" and env.default_episode_length == 100
    if name == "ant_star":
        assert env.default_episode_length == 500 and env.healthy_z_range == (0.2, 1.0)


def test_a_default_run_does_one_update_per_env_step_at_alpha_1():
    cfg = override(default_config("point_star"), {"train.total_env_steps": 2000, "sac.hidden": (16, 16),
                                                  "smm.disc_hidden": (16, 16)})
    m = jax.jit(make_train(cfg, envs.make("point_star")))(jax.random.key(0))[1]
    assert m["updates"].tolist() == [0, 1000]            # the first 1000 steps are the warm-up
    assert float(m["alpha"][1]) == 1.0


def test_metrics_shapes(tiny, tiny_runs):
    cfg, train = tiny
    m = tiny_runs[0][0]
    assert train.num_epochs == 3000 // 500 == 6
    assert m["env_steps"].tolist() == [500 * (i + 1) for i in range(6)]
    # the first 500 steps are the warm-up: no updates in epoch 0, 125 per epoch after
    assert m["updates"].tolist() == [0] + [125] * 5
    assert float(m["critic_loss"][0]) == 0.0 and float(m["critic_loss"][1]) != 0.0
    assert m["obs_mean"].shape == (6, 2) and m["goal_hits"].shape == (6, 0)
    for k in ("episode_return", "reward_env", "reward_state_entropy", "reward_latent_conditional",
              "reward_latent_entropy", "critic_loss", "disc_loss"):
        assert m[k].shape == (6,), k
    np.testing.assert_allclose(np.asarray(m["obs_mean"]).sum(-1), 1.0, rtol=1e-5)   # one-hot states
    # -c_latent * log p(z) with K = 2 and uniform p(z)
    np.testing.assert_allclose(np.asarray(m["reward_latent_entropy"][1:]), np.log(2.0), rtol=1e-5)


def test_epoch_metrics_are_totals_of_their_steps(tiny, tiny_runs):
    """The epoch sums its steps' metrics in the scan's carry: five epochs of 100 steps must add up
    to one of 500 (the same run, cut at other places), and the sums start afresh each epoch."""
    cfg, _ = tiny
    m500 = tiny_runs[0][0]
    m100 = jax.jit(make_train(override(cfg, {"train.steps_per_epoch": 100}), envs.make("two_state")))(
        jax.random.split(jax.random.key(0), 2)[0])[1]
    split = lambda k: np.asarray(m100[k], float).reshape(6, 5, *np.shape(m100[k])[1:])
    for k in ("updates", "episodes"):
        np.testing.assert_array_equal(split(k).sum(1), np.asarray(m500[k]), err_msg=k)
    for k in ("obs_mean", "r_env"):
        np.testing.assert_allclose(split(k).mean(1), np.asarray(m500[k]), rtol=1e-5, atol=1e-6, err_msg=k)
    # update metrics: means over the steps that updated (epoch 0 of 500 steps has none, 0 then)
    n = split("updates")
    crit = (split("critic_loss") * n).sum(1) / np.maximum(n.sum(1), 1)
    np.testing.assert_allclose(crit, np.asarray(m500["critic_loss"]), rtol=1e-4)


def test_vmap_epoch_keeps_the_learning_cond(tiny, tiny_runs):
    """vmap_epoch passes the counters in unbatched, so the learning/no-learning cond stays a cond
    (plain jax.vmap of the epoch turns it into a select); epoch by epoch it gives the whole run's
    numbers, with every leaf still per seed."""
    from smm_jax import vmap_epoch
    _, train = tiny
    keys = jax.random.split(jax.random.key(0), 2)
    ts = jax.jit(jax.vmap(train.init))(keys)
    assert "cond[" in str(jax.make_jaxpr(vmap_epoch(train.epoch))(ts))
    assert "cond[" not in str(jax.make_jaxpr(jax.vmap(train.epoch))(ts))
    epoch, ms = jax.jit(vmap_epoch(train.epoch)), []
    for _ in range(train.num_epochs):
        ts, m = epoch(ts)
        ms.append(m)
    assert ts.env_steps.shape == (2,) and ts.buffer.size.shape == (2,)
    _close(jax.tree.map(lambda *x: np.stack(x, 1), *ms), tiny_runs[1], rtol=2e-4, atol=2e-5)


def test_vmap_over_seeds_equals_each_seed_alone(tiny_runs):
    """vmap computes each seed's run, up to floating-point rounding: batched matmuls round otherwise,
    so this holds only to a tolerance, and only while few updates have passed. RL amplifies the
    rounding (on point_star's defaults a vmapped seed's trajectories differ from the same seed alone
    after one learning epoch: README). This tiny config is short enough to stay within 2e-4."""
    alone, together = tiny_runs
    for i, m in enumerate(alone):
        _close(m, jax.tree.map(lambda x: x[i], together), rtol=2e-4, atol=2e-5)
    assert not np.allclose(alone[0]["critic_loss"], alone[1]["critic_loss"])  # seeds differ


def test_vmapped_init_is_batched_from_the_start_but_its_counters():
    """Under vmap over seeds (and over a swept config leaf), train.init's state is batched in every
    leaf but the counters, as vmap_epoch's is: scan's batching rule then needs no fixpoint passes
    to find its batched carries (each pass batches the scan's whole body again; nested, they
    multiply). On the state as built, the zeros (replay, Adam moments, visits) were unbatched."""
    from jax._src.interpreters.batching import BatchTracer
    from smm_jax.batching import counters as _counters

    cfg = override(default_config("two_state"), TINY)
    env = envs.make("two_state")
    keys = jax.random.split(jax.random.key(0), 2)
    seen = {}

    def look(ts, tag):
        seen[tag] = ([isinstance(x, BatchTracer) for x in jax.tree.leaves(_counters(ts))],
                     [isinstance(x, BatchTracer) for x in jax.tree.leaves(ts)])
        return 0

    jax.eval_shape(jax.vmap(lambda k: look(make_train(cfg, env).init(k), "seeds")), keys)
    lrs = stack(cfg, {"sac.learning_rate": [1e-3, 5e-3]})
    jax.eval_shape(jax.vmap(lambda c: look(make_train(c, env).init(keys[0]), "lr")), lrs)
    for tag, (counters, leaves) in seen.items():
        assert not any(counters), tag
        assert sum(leaves) == len(leaves) - len(counters), (tag, sum(leaves), len(leaves))


def test_same_seed_is_bitwise_deterministic(tiny, tiny_runs):
    """The same seed, run alone twice on a CPU, gives bitwise the same metrics."""
    _, train = tiny
    again = jax.jit(train)(jax.random.split(jax.random.key(0), 2)[0])[1]
    for k, v in tiny_runs[0][0].items():
        np.testing.assert_array_equal(np.asarray(v), np.asarray(again[k]), err_msg=k)


def test_epoch_loop_compiles_once_and_matches_the_scan(tiny, tiny_runs):
    _, train = tiny
    traces = []

    def counted(ts):
        traces.append(1)
        return train.epoch(ts)

    epoch = jax.jit(counted)
    ts = jax.jit(train.init)(jax.random.split(jax.random.key(0), 2)[0])
    rows = []
    for _ in range(train.num_epochs):
        ts, m = epoch(ts)
        rows.append(m)
    assert len(traces) == 1, f"epoch was traced {len(traces)} times"
    loop = jax.tree.map(lambda *x: np.stack(x), *rows)
    _close(loop, tiny_runs[0][0], rtol=2e-4, atol=2e-5)


def test_vmap_sweeps_a_learning_rate(tiny):
    cfg, _ = tiny
    env = envs.make("two_state")
    lrs = [1e-3, 5e-3]
    swept = stack(cfg, {"sac.learning_rate": lrs})
    key = jax.random.key(3)
    run = jax.jit(jax.vmap(lambda c, k: make_train(c, env)(k)[1], in_axes=(0, None)))
    together = run(swept, key)
    alone = jax.jit(make_train(override(cfg, {"sac.learning_rate": lrs[1]}), env))(key)[1]
    _close(alone, jax.tree.map(lambda x: x[1], together), rtol=1e-3, atol=1e-4)
    assert not np.allclose(together["critic_loss"][0], together["critic_loss"][1])


@pytest.mark.slow
def test_two_state_smm_moves_the_marginal_towards_uniform_and_sac_stays_at_the_random_one():
    """Fig. 5: max-action-entropy SAC keeps the random policy's marginal (P(A) ~ 0.40); SMM's
    state-entropy reward moves P(A) towards 1/2. How far depends on the action-entropy scale: SMM
    maximises H[s] + alpha H[a|s], so at the protocol's alpha = 1 it stops near 0.42, at 0.1 near
    0.45-0.47 (seeds 0 and 1 on 2 cores, this suite's XLA flags); the figure's rerun measures both."""
    env = envs.make("two_state")
    p_a = {}
    for method, sets in (("smm", {"sac.init_alpha": 0.1}), ("sac", {})):
        cfg = override(default_config("two_state", method=method), sets)        # 20k env steps, K = 1
        m = jax.jit(make_train(cfg, env))(jax.random.key(0))[1]
        last = m["obs_mean"][-len(m["obs_mean"]) // 4:, 0]       # P(A), last quarter of training
        p_a[method] = float(np.mean(last))
    random_marginal = state_marginal(0.5, 100)[0]               # 0.399 for 100-step episodes from A
    print(f"P(A): SMM {p_a['smm']:.3f}, SAC {p_a['sac']:.3f}, uniform-random policy {random_marginal:.3f}")
    assert abs(p_a["sac"] - random_marginal) < 0.03
    assert p_a["smm"] - p_a["sac"] > 0.03 and p_a["smm"] < 0.52


def test_episodes_act_with_historical_snapshots():
    """history_prob = 1: once snapshots exist, every new episode acts with one of them (slot < H)."""
    cfg = override(default_config("two_state"), {**TINY, "smm.history_prob": 1.0, "smm.history_size": 3,
                                                 "env.episode_length": 20})
    ts, m = jax.jit(make_train(cfg, envs.make("two_state", episode_length=20)))(jax.random.key(0))
    assert int(ts.history_count) == 6                       # a snapshot after each of the 6 epochs
    assert np.all(np.asarray(ts.actor) < 3)                 # no episode acts with the current policy
    assert not bool(np.any(m["nonfinite"]))


POINT_SMALL = {"train.total_env_steps": 1000, "train.steps_per_epoch": 500, "train.learning_starts": 250,
               "train.num_envs": 4, "train.batch_size": 32, "train.updates_per_env_step": 0.25,
               "sac.hidden": (16, 16), "smm.disc_hidden": (16, 16)}


@pytest.fixture(scope="module")
def point_small():
    """A short point_star run (train.reset fresh, no evaluation): (cfg, env, (state, metrics))."""
    env = envs.make("point_star")
    cfg = override(default_config("point_star"), POINT_SMALL)
    return cfg, env, jax.jit(make_train(cfg, env))(jax.random.key(0))


def test_evaluation_episodes_leave_the_run_unchanged(point_small):
    """train.eval_episodes adds the mixture's evaluation (sampled or mean actions) to each epoch's
    metrics and changes none of the run's own numbers."""
    cfg, env, (_, plain) = point_small
    for actions in ("sample", "mean"):
        m = jax.jit(make_train(override(cfg, {"train.eval_episodes": 6, "train.eval_actions": actions}),
                               env))(
            jax.random.key(0))[1]
        for k, v in plain.items():
            np.testing.assert_array_equal(np.asarray(v), np.asarray(m[k]), err_msg=k)
        hits = np.asarray(m["eval_goal_hits"])
        assert (hits.shape == (2, 3) and np.all((hits >= 0) & (hits <= 1))
                and np.all(np.isfinite(m["eval_return"])))
        assert np.all(np.isclose(hits * 6, np.round(hits * 6)))          # a share of 6 episodes


class NoisyStart:
    """A brax-style env whose reset draws its observation, which no step changes (2-step episodes)."""
    default_episode_length, num_goals, observation_size, action_size, backend = 2, 0, 2, 1, "none"

    def reset(self, rng):
        from brax.envs.base import State
        zero = jax.numpy.zeros(())
        return State(pipeline_state=None, obs=jax.random.uniform(rng, (2,)), reward=zero, done=zero,
                     metrics={})

    def step(self, state, action):
        return state


@pytest.mark.parametrize("reset", ["fresh", "first"])
def test_each_episode_starts_from_a_new_reset_draw_or_the_first(reset):
    """train.reset = "fresh" (default, gym's resets): every episode of an env starts from a new reset
    draw; "first" (brax's AutoResetWrapper): from that env's first reset state."""
    cfg = override(default_config("point_star"), {
        "density.kind": "vae", "sac.hidden": (4,), "smm.disc_hidden": (4,), "smm.num_skills": 2,
        "train.num_envs": 2, "train.total_env_steps": 40, "train.steps_per_epoch": 20,
        "train.learning_starts": 10,
        "train.batch_size": 4, "train.updates_per_env_step": 0.0, "train.reset": reset})
    assert default_config("point_star").train.reset == "fresh"
    ts, _ = jax.jit(make_train(cfg, NoisyStart()))(jax.random.key(0))
    s = np.asarray(ts.buffer.data["s"]).reshape(20, 2, 2)     # (step, env, obs)
    starts = s[::2]                                           # each env's 10 episode starts
    for i in range(2):
        distinct = len({tuple(x) for x in starts[:, i]})
        assert distinct == (10 if reset == "fresh" else 1), (reset, starts[:, i])
    assert not np.array_equal(starts[0, 0], starts[0, 1])     # the envs' first draws differ either way


def test_fresh_resets_leave_a_box2d_point_run_unchanged(point_small):
    """The Box2D point's reset draws nothing (the origin, at rest): train.reset fresh and first give
    bitwise the same run."""
    cfg, env, fresh = point_small
    assert cfg.train.reset == "fresh"
    first = jax.jit(make_train(override(cfg, {"train.reset": "first"}), env))(jax.random.key(0))
    for k, v in fresh[1].items():
        np.testing.assert_array_equal(np.asarray(v), np.asarray(first[1][k]), err_msg=k)
    np.testing.assert_array_equal(np.asarray(fresh[0].buffer.data["s2"]),
                                  np.asarray(first[0].buffer.data["s2"]))
