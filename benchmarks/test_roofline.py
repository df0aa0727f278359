"""benchmarks.roofline: the flop count of a known matmul is exact, and an update's parts are the
ones its method runs (SMM with the VAE = SAC + d + q; the histogram adds no learned q)."""
from __future__ import annotations

import jax.numpy as jnp

from benchmarks import roofline
from benchmarks.vs_released import METHODS
from smm_jax import default_config, override


def test_flops_counts_a_matmul_as_two_per_multiply_add():
    assert roofline.flops(lambda a, b: a @ b, jnp.ones((8, 5)), jnp.ones((5, 3))) == 2 * 8 * 5 * 3


def _parts(name, **sets):
    method, base = METHODS[name]
    return roofline.update_flops(override(default_config("point_star", method), {**base, **sets}))


def test_update_parts_follow_the_method_and_its_nets():
    small = {"sac.hidden": [32, 32], "smm.disc_hidden": [32, 32], "density.vae_hidden": 16,
             "density.vae_code": 8, "train.batch_size": 16}
    sac, vae, hist = _parts("sac", **small), _parts("smm_vae", **small), _parts("smm_histogram", **small)
    assert set(sac) == {"sac"} and set(vae) == {"sac", "d", "q"} and set(hist) == {"sac", "d"}
    # both SMMs run the same SAC and d; K = 4's one-hot widens SAC's inputs over plain SAC's
    assert vae["sac"] == hist["sac"] > sac["sac"] and vae["d"] == hist["d"]
    wider = _parts("smm_vae", **{**small, "density.vae_hidden": 32})
    assert wider["q"] > 1.5 * vae["q"] and wider["d"] == vae["d"]
