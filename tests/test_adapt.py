"""Test-time adaptation: the p(z) posterior and fine-tuning on a goal SMM covered (point_star)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from smm_jax import default_config, override
from smm_jax.adapt import make_finetune, pz_posterior
from smm_jax.evaluate import make_evaluate

from conftest import POINT_STAR_SHORT


def test_posterior_moves_mass_to_successful_skills():
    p = np.exp(np.asarray(pz_posterior(jnp.array([0.0, 8.0, 2.0, 0.0]), jnp.full(4, 8.0))))
    np.testing.assert_allclose(p.sum(), 1.0, rtol=1e-6)
    assert p[1] > p[2] > p[0] == pytest.approx(p[3])
    # no evidence: the prior stays
    np.testing.assert_allclose(np.exp(np.asarray(pz_posterior(jnp.zeros(3), jnp.zeros(3)))), 1 / 3, rtol=1e-6)


@pytest.mark.slow
def test_finetuning_reaches_a_goal_smm_covered_and_posterior_concentrates(point_star_runs):
    cfg = override(default_config("point_star", "smm"), POINT_STAR_SHORT)
    K, E = cfg.smm.num_skills, 8
    ts = jax.tree.map(lambda x: x[0], point_star_runs["smm"][0])        # seed 0's trained state
    ev = jax.jit(make_evaluate(cfg, envs.make("point_star"), episodes=E))
    out = ev(ts.sac.policy, ts.history, ts.history_count, jax.random.key(1))
    coverage = np.stack([np.asarray(out[f"skill_{k}"]["coverage"]) for k in range(K)])   # (K, goals)
    goal = int(np.argmax(coverage.sum(0)))
    assert coverage[:, goal].sum() > 0, f"SMM reached no goal in evaluation: {coverage}"
    logits = pz_posterior(coverage[:, goal] * E, jnp.full(K, float(E)))
    p = np.exp(np.asarray(logits))
    c = coverage[:, goal]
    print(f"goal {goal}: per-skill coverage {c}, posterior p(z) {np.round(p, 3)}")
    order = np.argsort(c, kind="stable")
    assert np.all(np.diff(p[order]) >= -1e-6)               # more success, more mass
    assert p.max() > 1.2 / K and p.min() < 1 / K            # moved away from uniform, towards the best
    episodes = 10
    ft = jax.jit(make_finetune(cfg, goal, episodes=episodes, num_envs=2))
    _, first, m = ft(ts, logits, jax.random.key(2))
    print(f"fine-tuning on goal {goal}: first success in episode {int(first)} of {episodes}")
    assert int(first) <= episodes
    assert float(np.asarray(m["goal_hits"])[:, goal].sum()) > 0
