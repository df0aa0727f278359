"""Unit tests of the pure pieces: reward, histogram density, ring buffer, SAC, config."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax import ConfigError, default_config, override, replay
from smm_jax.config import SMMConfig, SACConfig, from_dict, keys, stack, to_dict
from smm_jax.density import histogram
from smm_jax.rewards import smm_reward
from smm_jax.sac import Batch, make_sac


def test_reward_terms_and_sign():
    c = SMMConfig(state_entropy_coeff=2.0, latent_conditional_entropy_coeff=3.0, latent_entropy_coeff=5.0,
                  rl_coeff=0.5, reward_scale=10.0)
    r_env, log_q, log_d, log_pz = jnp.array([1.0]), jnp.array([-2.0]), jnp.array([-0.5]), jnp.log(0.25)
    r, t = smm_reward(r_env, log_q, log_d, log_pz, c)
    assert t["reward_env"] == pytest.approx(5.0)                  # c_rl * scale * r_env
    assert t["reward_state_entropy"] == pytest.approx(4.0)        # -c_state * log q
    assert t["reward_latent_conditional"] == pytest.approx(-1.5)  # +c_lc * log d  (paper's sign)
    assert t["reward_latent_entropy"] == pytest.approx(-5.0 * np.log(0.25))
    assert r[0] == pytest.approx(5.0 + 4.0 - 1.5 - 5.0 * np.log(0.25))
    _, t2 = smm_reward(r_env, log_q, log_d, log_pz, c.replace(released_code_sign=True))
    assert t2["reward_latent_conditional"] == pytest.approx(1.5)  # released code: -log d


def test_histogram_log_prob_matches_numpy_counts():
    grid = histogram.make_grid((0, 1), ((-1.0, 1.0), (0.0, 2.0)), 0.5)
    assert grid.shape == (4, 4)
    rng = np.random.default_rng(0)
    s = rng.uniform([-1, 0], [1, 2], size=(500, 2)).astype(np.float32)
    z = rng.integers(0, 3, 500)
    h = histogram.observe(histogram.init(3, grid), jnp.asarray(s), jnp.asarray(z))
    cells = np.floor((s - np.array([-1.0, 0.0])) / 0.5).astype(int)
    counts = np.zeros((3, 4, 4))
    np.add.at(counts, (z, cells[:, 0], cells[:, 1]), 1)
    np.testing.assert_array_equal(np.asarray(histogram.visits(h)), counts)
    lp = histogram.log_prob(h, jnp.asarray(s), jnp.asarray(z))
    expect = np.log(counts[z, cells[:, 0], cells[:, 1]] / counts.sum((1, 2))[z])
    np.testing.assert_allclose(np.asarray(lp), expect, rtol=1e-5)
    # unseen bin -> floor count; off-grid states land in the edge bin
    empty = histogram.init(1, grid)
    assert float(histogram.log_prob(empty, jnp.zeros((1, 2)), jnp.zeros(1, jnp.int32), 1.0)[0]) == 0.0
    assert int(histogram.bin_index(grid, jnp.array([5.0, -3.0]))) == int(histogram.bin_index(grid, jnp.array([0.9, 0.1])))


def test_ring_buffer_wraps_around():
    buf = replay.init({"x": jnp.zeros(2), "i": jnp.zeros((), jnp.int32)}, capacity=5)
    add = jax.jit(replay.add)
    for step in range(4):  # 4 adds of 3 rows -> 12 rows written into 5 slots
        rows = jnp.arange(3 * step, 3 * step + 3)
        buf = add(buf, {"x": jnp.stack([rows, rows], -1).astype(jnp.float32), "i": rows})
    assert int(buf.size) == 5 and int(buf.ptr) == 12 % 5
    # the last 5 rows written were 7..11, at positions 7%5 .. 11%5
    np.testing.assert_array_equal(np.sort(np.asarray(buf.data["i"])), np.arange(7, 12))
    assert int(buf.data["i"][11 % 5]) == 11
    batch = replay.sample(buf, jax.random.key(0), 64)
    assert set(np.asarray(batch["i"]).tolist()) <= set(range(7, 12))
    assert bool(replay.can_sample(buf, 5)) and not bool(replay.can_sample(buf, 6))


def _tiny_batch(n, r, done):
    return Batch(s=jnp.zeros((n, 1)), z=jnp.ones((n, 1)), a=jnp.zeros((n, 1)), r=jnp.full((n,), r),
                 s2=jnp.zeros((n, 1)), done=jnp.full((n,), done))


def test_sac_critic_learns_the_terminal_reward_and_alpha_follows_entropy():
    c = SACConfig(hidden=(32, 32), learning_rate=3e-3, alpha_learning_rate=3e-2, target_entropy=-5.0,
                  learn_alpha=True)
    sac = make_sac(c, obs_size=1, action_size=1, num_skills=1)
    st = sac.init(jax.random.key(0))
    upd = jax.jit(sac.update)
    b = _tiny_batch(64, r=2.0, done=1.0)       # terminal transitions: Q* = r exactly
    for i in range(400):
        st, m = upd(st, b, jax.random.key(i))
    q = sac.critic_values(st.critic, b.s, b.z, b.a)
    np.testing.assert_allclose(np.asarray(q), 2.0, atol=0.1)
    # entropy (about 1) is above the target (-5): alpha must have gone down from 1
    assert float(m["alpha"]) < 0.5
    # the default (the paper's entropy scale) keeps alpha at init_alpha whatever the entropy
    fixed = make_sac(c.replace(learn_alpha=False), obs_size=1, action_size=1, num_skills=1)
    st = fixed.init(jax.random.key(0))
    for i in range(20):
        st, m = jax.jit(fixed.update)(st, b, jax.random.key(i))
    assert float(m["alpha"]) == 1.0 and float(m["alpha_loss"]) == 0.0


@pytest.mark.parametrize("variant", ["v1", "twin_q"])
def test_sac_bootstraps_when_not_done_and_no_entropy_mode(variant):
    """Never-terminal transitions of reward 1 at discount 0.5: Q(s, a) tends to about 2 (exactly 2
    where the policy's actions share a's value; the replayed action is the only one fitted), far
    from the 1 of a cut bootstrap."""
    c = SACConfig(hidden=(32, 32), learning_rate=3e-3, discount=0.5, action_entropy=False, tau=0.05,
                  variant=variant)
    sac = make_sac(c, obs_size=1, action_size=1, num_skills=1)
    st = sac.init(jax.random.key(1))
    upd = jax.jit(sac.update)
    b = _tiny_batch(64, r=1.0, done=0.0)       # never terminal: Q* = r / (1 - gamma) = 2
    for i in range(1500):
        st, m = upd(st, b, jax.random.key(i))
    assert float(m["alpha"]) == 0.0
    np.testing.assert_allclose(np.asarray(sac.critic_values(st.critic, b.s, b.z, b.a)), 2.0, atol=0.25)


def test_override_parses_checks_and_suggests():
    cfg = default_config("two_state")
    cfg = override(cfg, {"smm.num_skills": "3", "sac.learning_rate": "1e-3", "sac.hidden": "[16, 16]",
                         "sac.action_entropy": "false", "env.episode_length": 50})
    assert cfg.smm.num_skills == 3 and cfg.sac.learning_rate == 1e-3 and cfg.sac.hidden == (16, 16)
    assert cfg.sac.action_entropy is False and cfg.env.kwargs() == {"episode_length": 50}
    with pytest.raises(ConfigError, match="did you mean 'smm.num_skills'"):
        override(cfg, {"smm.num_skill": 2})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer >= 1"):
        override(cfg, {"smm.num_skills": 0})
    with pytest.raises(ConfigError, match="train.batch_size must be <= train.buffer_capacity"):
        override(cfg, {"train.batch_size": 512, "train.buffer_capacity": 100})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer"):
        override(cfg, {"smm.num_skills": "two"})
    with pytest.raises(ConfigError, match="method must be one of"):
        default_config("two_state", method="ppo")
    assert from_dict(to_dict(cfg)) == cfg
    assert "train.updates_per_env_step" in keys(cfg) and "env.start_state" in keys(cfg)


def test_stack_rejects_static_fields():
    cfg = default_config("two_state")
    st = stack(cfg, {"sac.learning_rate": [1e-3, 3e-4]})
    assert st.sac.learning_rate.shape == (2,) and st.smm.reward_scale.shape == (2,)
    with pytest.raises(ConfigError, match="static"):
        stack(cfg, {"smm.num_skills": [1, 2]})


def test_target_distribution_and_distances_on_the_star_grid():
    import envs
    from smm_jax.evaluate import distances_to_target, hall_fractions, target_distribution
    from smm_jax.env_spec import spec_of

    cfg = override(default_config("point_star"), {"density.bin_width": 0.25})   # halls cut finely
    env = envs.make("point_star")
    grid = spec_of(cfg, env).grid
    p = np.asarray(target_distribution(cfg, env, grid))
    assert p.sum() == pytest.approx(1.0, rel=1e-5)
    # a goal's states are exp(reward_scale * 1/3) times likelier than other free states; walls get 0
    full = np.median(p[p > 0])                    # a cell wholly in free space, away from the goals
    assert p.max() / full == pytest.approx(np.exp(10.0 / 3), rel=1e-4)
    assert p.min() == 0.0 and float(np.sum(p > 0)) < p.size
    tv, kl = distances_to_target(jnp.asarray(p), jnp.asarray(p))
    assert float(tv) < 1e-6 and abs(float(kl)) < 1e-6
    one = np.zeros_like(p)
    one[np.argmax(p)] = 5.0                      # all visits in one goal cell
    tv, kl = distances_to_target(jnp.asarray(one), jnp.asarray(p))
    assert float(tv) == pytest.approx(1 - p.max(), rel=1e-5) and float(kl) == pytest.approx(-np.log(p.max()), rel=1e-5)
    fr = np.asarray(hall_fractions(jnp.asarray(p), env, grid))
    assert fr.shape == (4,) and fr.sum() == pytest.approx(1.0, rel=1e-5)
    np.testing.assert_allclose(fr[1:], fr[1], rtol=0.05)    # the three halls are alike


def test_profile_step_names_each_kernel_after_its_smm_scope():
    """benchmarks.profile_step's attribution: every instruction of a compiled SAC update maps to
    the smm.* scopes it was traced in, the backward pass marked."""
    from benchmarks.profile_step import op_names, scope
    from smm_jax.sac import Batch, make_sac

    cfg = default_config("point_star")
    sac = make_sac(cfg.sac, 4, 2, 3)
    st = sac.init(jax.random.key(0))
    b = Batch(jnp.zeros((8, 4)), jnp.zeros((8, 3)), jnp.zeros((8, 2)), jnp.zeros(8), jnp.zeros((8, 4)),
              jnp.zeros(8))
    names = op_names(jax.jit(sac.update).lower(st, b, jax.random.key(1)).compile().as_text())
    scopes = {scope(op) for op in names.values()}
    assert {"sac/critic", "sac/critic (grad)", "sac/actor (grad)", "sac/adam", "sac/target"} <= scopes
    assert scope('jit(f)/smm.update/smm.sac/transpose(jvp(smm.update/smm.sac/smm.critic))/dot') == \
        "update/sac/critic (grad)"
    assert scope("jit(f)/while/body/add") == "other"
    # a GPU kernel run inside a CUDA graph: its hlo_op names the graph, so its own name is used
    from types import SimpleNamespace

    from benchmarks.profile_step import _hlo_op, _launch
    ev = SimpleNamespace(name="gemm_fusion_dot_69", stats=[("hlo_op", "command_buffer_209"), (
        "kernel_details", "regs:63 static_shared:0 dynamic_shared:18432 grid:8,1,1 block:64,1,1 occ_pct:37.")])
    assert _hlo_op(ev) == "gemm_fusion_dot_69" and _launch(ev) == "grid:8,1,1 block:64,1,1"
    assert _hlo_op(SimpleNamespace(name="x", stats=[("hlo_op", "fusion.3")])) == "fusion.3"


def test_profile_step_summarises_a_kept_trace(tmp_path):
    """profile_step keeps the compiled program and the trace together, and ``summarise`` (what
    ``--from-trace`` runs) attributes the traced kernels' time to their smm scopes."""
    import gzip
    import json

    from benchmarks.profile_step import main, summarise

    @jax.named_scope("smm.piece")
    def piece(x):
        return jnp.tanh(x @ x) + 1.0

    f = jax.jit(lambda x: piece(x) * 2.0).lower(jnp.ones((64, 64))).compile()
    d = tmp_path / "S1"
    d.mkdir()
    with gzip.open(d / "epoch.hlo.txt.gz", "wt") as fh:
        fh.write(f.as_text())
    (d / "meta.json").write_text(json.dumps({"seeds": 1, "train_steps_per_epoch": 2}))
    jax.block_until_ready(f(jnp.ones((64, 64))))
    with jax.profiler.trace(str(d)):
        jax.block_until_ready(f(jnp.ones((64, 64))))
    r = summarise(d, 3)
    assert r["seeds"] == 1 and r["kernels_per_train_step"] > 0
    assert "piece" in {row["scope"] for row in r["scopes"]}
    assert len(main(["--from-trace", str(tmp_path)])) == 1
    with pytest.raises(SystemExit, match="no S<seeds>/meta.json"):
        main(["--from-trace", str(tmp_path / "none")])


def test_benchmark_unroll_substeps_keeps_the_physics():
    """benchmarks.common.unroll_substeps (an A/B of the physics substep loop) steps point_star to
    the same states as the env's own scan."""
    from benchmarks.common import unroll_substeps

    from envs.point_mjx import PointStarMJX   # the MJX point (point_star's Box2D point has no substeps)

    plain, unrolled = PointStarMJX(), unroll_substeps(PointStarMJX())
    a = jnp.array([0.7, -0.4])

    def run(env):
        s, step = jax.jit(env.reset)(jax.random.key(0)), jax.jit(env.step)
        for _ in range(3):
            s = step(s, a)
        return s.obs

    np.testing.assert_allclose(np.asarray(run(unrolled)), np.asarray(run(plain)), rtol=1e-6, atol=1e-7)
    s = jax.eval_shape(plain.reset, jax.random.key(0))
    tag = f"unroll={plain._n_frames}"     # the substep scan, unrolled in one and not the other
    assert tag in str(jax.make_jaxpr(unrolled.step)(s, a)) and tag not in str(jax.make_jaxpr(plain.step)(s, a))


def _weight_copies_per_update(sac, st, b) -> list:
    """Weight-matrix copies (>= 2-D f32) in the body of a compiled scan of SAC updates."""
    import re

    def run(st, keys):
        return jax.lax.scan(lambda s, k: (sac.update(s, b, k)[0], None), st, keys)[0]
    txt = jax.jit(run).lower(st, jax.random.split(jax.random.key(1), 3)).compile().as_text()
    bodies = []
    for name in re.findall(r"while\(.*?body=%?([\w.\-]+)", txt):
        start = txt.index(f"\n%{name} (") + 1
        bodies.append(txt[start:txt.index("\n}\n", start)])
    update_body = max(bodies, key=len)      # the others are the RNG's small loops
    return re.findall(r"= f32\[(\d+(?:,\d+)+)\]\S* copy\(", update_body)


def test_updates_write_parameters_in_place_without_copies(monkeypatch):
    """networks.after_all joins the gradients so that every optimizer write follows every read of
    the old parameters: a compiled scan of SAC updates then copies no weight matrix per update,
    while without the join XLA copies the Q and policy weights before each in-place step. The
    join keeps finite gradients as they are and spreads a non-finite one to every leaf."""
    import smm_jax.networks
    from smm_jax.networks import after_all

    cfg = default_config("point_star")
    b = Batch(jnp.ones((8, 4)), jnp.zeros((8, 3)).at[:, 0].set(1.0), jnp.zeros((8, 2)), jnp.ones(8),
              jnp.ones((8, 4)), jnp.zeros(8))
    sac = make_sac(cfg.sac, 4, 2, 3)
    st = sac.init(jax.random.key(0))
    assert _weight_copies_per_update(sac, st, b) == []
    monkeypatch.setattr(smm_jax.networks, "after_all", lambda g: g)
    assert len(_weight_copies_per_update(make_sac(cfg.sac, 4, 2, 3), st, b)) >= 4

    g = {"a": jnp.arange(3.0), "b": -jnp.ones((2, 2))}
    out = after_all(g)
    assert all(bool(jnp.array_equal(out[k], g[k])) for k in g)
    bad = after_all({"a": jnp.array([jnp.inf, 1.0]), "b": jnp.ones(2)})
    assert bool(jnp.all(jnp.isnan(bad["b"])))


def test_summed_scan_equals_per_leaf_sums_and_keeps_dtypes():
    """train.summed_scan sums a step's metrics as one flat vector: the same totals as a per-leaf
    sum, integer counts back as integers, and the carry threaded through as lax.scan does."""
    from smm_jax.train import summed_scan

    def body(c, x):
        m = {"loss": x * 0.5, "count": (x > 1.0).astype(jnp.int32), "vec": jnp.stack([x, -x, x * x])}
        return c + 1, m
    xs = jnp.asarray([0.5, 1.5, 2.25, 3.0])
    zeros = {"loss": jnp.zeros(()), "count": jnp.zeros((), jnp.int32), "vec": jnp.zeros(3)}
    carry, total = jax.jit(lambda xs: summed_scan(body, jnp.zeros((), jnp.int32), zeros, xs))(xs)
    assert int(carry) == 4
    assert total["count"].dtype == jnp.int32 and int(total["count"]) == 3
    np.testing.assert_allclose(total["loss"], 0.5 * xs.sum(), rtol=1e-6)
    np.testing.assert_allclose(total["vec"], [xs.sum(), -xs.sum(), (xs * xs).sum()], rtol=1e-6)
    _, total = summed_scan(lambda c, _: body(c, jnp.asarray(2.0)), 0, zeros, None, length=3)   # xs=None, length
    assert int(total["count"]) == 3 and float(total["loss"]) == 3.0
