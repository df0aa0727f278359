"""point_star learning: SMM's coverage vs SAC, and test-time adaptation (p(z) posterior, fine-tuning
on a goal SMM covered). One short training per method serves every test here (one file, so that
pytest-xdist's --dist loadfile keeps them on one worker)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from smm_jax import default_config, make_train, override
from smm_jax.adapt import make_finetune, pz_posterior
from smm_jax.evaluate import make_evaluate

# the default config (the protocol: 8 envs, 1 update per env step) with small nets, 20k env steps,
# 3 seeds vmapped
POINT_STAR_SHORT = {"train.total_env_steps": 20_000, "sac.hidden": (64, 64), "smm.disc_hidden": (64, 64)}


@pytest.fixture(scope="module")
def point_star_runs():
    env = envs.make("point_star")
    keys = jax.random.split(jax.random.key(0), 3)
    return {method: jax.jit(jax.vmap(
                make_train(override(default_config("point_star", method), POINT_STAR_SHORT), env)))(keys)
            for method in ("smm", "sac")}


@pytest.mark.slow
def test_point_star_smm_mixture_spreads_its_visits_more_evenly_than_sac(point_star_runs):
    """Same env steps and seeds: SMM (K = 4) visits the maze's 1 m bins more evenly (higher entropy
    of the visit histogram) than SAC, which piles its visits into the goal it found. (Under the
    released dynamics random actions reach every bin within 20k steps, so both visit all of them.)"""
    h = {}
    for method, (ts, _) in point_star_runs.items():
        c = np.asarray(ts.visits.counts, float).sum(1)                   # (seeds, bins), all skills
        p = c / c.sum(-1, keepdims=True)
        h[method] = -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), -1)
    print(f"visit entropy (nats) per seed: SMM K=4 {np.round(h['smm'], 3)}, SAC {np.round(h['sac'], 3)}")
    # measured (keys from key 0, 2 CPU cores): SMM 3.88 / 3.87 / 3.90, SAC 3.67 / 3.63 / 3.33
    assert h["smm"].mean() > h["sac"].mean() + 0.25


def test_posterior_moves_mass_to_successful_skills():
    p = np.exp(np.asarray(pz_posterior(jnp.array([0.0, 8.0, 2.0, 0.0]), jnp.full(4, 8.0))))
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-6)
    assert p[1] > p[2] > p[0] == pytest.approx(p[3])
    # no evidence: the prior stays
    np.testing.assert_allclose(np.exp(np.asarray(pz_posterior(jnp.zeros(3), jnp.zeros(3)))), 1 / 3, rtol=1e-6)


@pytest.mark.slow
def test_adaptation_reaches_a_goal_smm_covered_and_posterior_concentrates(point_star_runs):
    """The released code's test-time protocol: p(z) moves to the skills that reached the goal, and the trained
    policy acts on that p(z) with no gradient updates; it enters the goal within the first few episodes for
    every key (on the seed and goal whose skills' coverage differs most). (With SAC updates on the sparse goal
    reward at alpha 1, 3 of these 8 keys found it within 10 episodes: the updates first wash the skill out.)
    """
    cfg = override(default_config("point_star", "smm"), POINT_STAR_SHORT)
    K, E = cfg.smm.num_skills, 8
    ev = jax.jit(make_evaluate(cfg, envs.make("point_star"), episodes=E))
    trained = point_star_runs["smm"][0]
    covs = []
    for i in range(3):   # per seed: (K, goals) share of each skill's episodes that entered each goal
        ts = jax.tree.map(lambda x: x[i], trained)
        out = ev(ts.sac.policy, ts.history, ts.history_count, jax.random.key(1))
        covs.append(np.stack([np.asarray(out[f"skill_{k}"]["coverage"]) for k in range(K)]))
    # the (seed, goal) whose skills differ most: after 20k env steps from the release's init the
    # skills of a seed often all go to one goal, and then p(z) has nothing to choose between
    seed, goal = max(((i, g) for i in range(3) for g in range(covs[0].shape[1])),
                     key=lambda ig: np.ptp(covs[ig[0]][:, ig[1]]))
    coverage, ts = covs[seed], jax.tree.map(lambda x: x[seed], trained)
    assert coverage[:, goal].sum() > 0, f"SMM reached no goal in evaluation: {covs}"
    logits = pz_posterior(coverage[:, goal] * E, jnp.full(K, float(E)))
    p = np.exp(np.asarray(logits))
    c = coverage[:, goal]
    print(f"seed {seed}, goal {goal}: per-skill coverage {c}, posterior p(z) {np.round(p, 3)}")
    order = np.argsort(c, kind="stable")
    assert np.all(np.diff(p[order]) >= -1e-6)               # more success, more mass
    assert p.max() > 1.2 / K and p.min() < 1 / K            # moved away from uniform, towards the best
    episodes = 10
    ft = make_finetune(override(cfg, {"train.updates_per_env_step": 0}), goal, episodes=episodes, num_envs=2)
    first, hits = jax.jit(jax.vmap(lambda k: ft(ts, logits, k)[1:]))(jax.random.split(jax.random.key(2), 8))
    first = np.asarray(first)
    print(f"adapting to goal {goal}: first success in episodes {first.tolist()} (of {episodes})")
    assert first.max() <= 5                                  # measured: 1-3 (seed 2, goal 1)
    assert np.all(np.asarray(hits["goal_hits"])[..., goal].sum(-1) > 0)
