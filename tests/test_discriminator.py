"""smm_jax.discriminator: d(z|s) learns to tell two skills' states apart, its log d(z|s) is read
before its step, and it looks only at its observation axes."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax.discriminator import log_d_of, make_discriminator
from smm_jax.networks import MLP

HIDDEN, BATCH, STEPS = (32, 32), 128, 150
LOG_HALF = float(np.log(0.5))


def _batch(key, dim=3):
    """Skill 0's states around (-1, 0), skill 1's around (+1, 0) on axes 0-1 (std 0.3: the Bayes
    classifier is right 99.96% of the time); axis 2 is noise shared by both skills."""
    kz, ks = jax.random.split(key)
    z = jax.random.randint(kz, (BATCH,), 0, 2)
    centre = jnp.zeros((BATCH, dim)).at[:, 0].set(2.0 * z - 1.0)
    return centre + 0.3 * jax.random.normal(ks, (BATCH, dim)), z


def _train(axes, init_scheme="rlkit"):
    """d after STEPS fits on fresh batches: (first fit's log d and metrics, last fit's, held-out log d)."""
    disc = make_discriminator(HIDDEN, 2, 1e-3, axes, init_scheme)

    @jax.jit
    def run(key):
        k_init, k_fit, k_test = jax.random.split(key, 3)

        def step(st, k):
            s, z = _batch(k)
            st, log_d, m = disc.fit(st, s, z)
            return st, (jnp.mean(log_d), m["disc_accuracy"], m["disc_loss"])

        st, (log_d, acc, loss) = jax.lax.scan(step, disc.init(k_init), jax.random.split(k_fit, STEPS))
        s, z = _batch(k_test)
        return log_d, acc, loss, st, s, z

    return disc, run(jax.random.key(0))


def test_d_tells_two_skills_apart_after_some_fits_and_starts_at_chance():
    disc, (log_d, acc, loss, st, s, z) = _train(axes=(0, 1))
    # the rlkit init's last layer is U(+-3e-3): d starts at 1/2 for both skills
    assert abs(float(log_d[0]) - LOG_HALF) < 0.01 and abs(float(loss[0]) + LOG_HALF) < 0.01
    assert 0.3 < float(acc[0]) < 0.7
    assert float(acc[-10:].mean()) > 0.97
    assert float(log_d[-10:].mean()) > -0.1 and float(loss[-1]) < 0.1
    # held-out states: log d of the right skill near 0, of the wrong one far below
    logits = MLP(HIDDEN, 2, "rlkit").apply(st.params, s[:, :2])
    right, wrong = log_d_of(logits, z), log_d_of(logits, 1 - z)
    assert float(jnp.median(right)) > -0.05 and float(jnp.median(wrong)) < -3.0
    assert float(jnp.mean(right > wrong)) > 0.97


def test_d_sees_only_its_axes():
    """On axis 2 alone (noise that both skills share) d cannot beat chance."""
    _, (log_d, acc, *_) = _train(axes=(2,))
    assert abs(float(acc[-20:].mean()) - 0.5) < 0.08
    assert abs(float(log_d[-20:].mean()) - LOG_HALF) < 0.05


def test_log_d_comes_from_d_before_its_step():
    disc = make_discriminator(HIDDEN, 2, 1e-2, (0, 1), "flax")
    st = disc.init(jax.random.key(1))
    s, z = _batch(jax.random.key(2))
    new, log_d, m = jax.jit(disc.fit)(st, s, z)
    apply = jax.jit(MLP(HIDDEN, 2, "flax").apply)
    before = log_d_of(apply(st.params, s[:, :2]), z)
    np.testing.assert_allclose(log_d, before, rtol=1e-6)
    assert float(m["disc_loss"]) == pytest.approx(-float(before.mean()), rel=1e-6)
    after = log_d_of(apply(new.params, s[:, :2]), z)
    assert float(after.mean()) > float(before.mean())    # the step moved d toward the labels


def test_log_d_of_picks_the_skills_log_softmax():
    logits = jnp.array([[0.0, 0.0, 0.0], [2.0, 0.0, -1.0]])
    np.testing.assert_allclose(log_d_of(logits, jnp.array([1, 0])),
                               [np.log(1 / 3), 2.0 - np.log(np.exp(2.0) + 1 + np.exp(-1.0))], rtol=1e-6)
