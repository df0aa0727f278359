"""Seeds sharded over several devices (forced host devices on the CPU) give the single-device numbers."""
import os
import subprocess
import sys
import textwrap

import jax
import pytest

from smm_jax import config, parallel

SCRIPT = textwrap.dedent('''
    import os
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    import jax, numpy as np
    from smm_jax import default_config, override, make_train
    from smm_jax.parallel import seed_mesh, sharded
    from smm_jax.train import vmap_epoch
    assert len(jax.devices()) == 4
    cfg = override(default_config("two_state"), {"train.total_env_steps": 1500, "train.steps_per_epoch": 500,
        "train.learning_starts": 500, "train.num_envs": 4, "train.batch_size": 32, "sac.hidden": (16, 16),
        "smm.num_skills": 2, "smm.disc_hidden": (16, 16)})
    train = make_train(cfg)
    keys = jax.random.split(jax.random.key(0), 8)
    mesh = seed_mesh()
    init, epoch = sharded(train.init, mesh), sharded(train.epoch, mesh, batch=vmap_epoch)
    one_init, one_epoch = jax.jit(jax.vmap(train.init)), jax.jit(vmap_epoch(train.epoch))
    ts, ts1 = init(keys), one_init(keys)
    assert len(ts.sac.log_alpha.sharding.device_set) == 4
    for _ in range(3):
        ts, m = epoch(ts)
        ts1, m1 = one_epoch(ts1)
    # 2 seeds per device vs 8 in one vmap: matmuls of other batch sizes sum in another order, and
    # 3 epochs of training grow that rounding to ~1e-5 (seen: action_entropy, rel. 1.3e-5). A wrong
    # key or shard would differ at O(1).
    for k in m:
        np.testing.assert_allclose(np.asarray(m[k], float), np.asarray(m1[k], float), rtol=1e-4, atol=1e-5,
                                   err_msg=k)
    print("sharded == single device over", len(jax.devices()), "devices")
''')


@pytest.mark.slow   # a subprocess with 4 host devices compiles the trainer twice
def test_sharded_seeds_match_one_device():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "sharded == single device over 4 devices" in out.stdout


def test_device_and_seed_count_errors():
    with pytest.raises(config.ConfigError, match="--devices must be 'all' or a number in 1..1"):
        parallel.resolve_devices("3")
    with pytest.raises(config.ConfigError, match="--devices must be"):
        parallel.resolve_devices("many")
    assert len(parallel.resolve_devices("all")) == len(jax.devices())
