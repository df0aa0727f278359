"""Timing worker for the *released* PyTorch SMM code (RLAgent/state-marginal-matching, rlkit-based).

Run with the release's own interpreter (never imported by smm_jax, imports no jax and nothing from
this repository):

    RELEASE_VENV/bin/python benchmarks/released_worker.py RELEASE_TREE \
        '{"method": "smm_vae", "steps_per_epoch": 400, "learning_starts": 1000}'

(``benchmarks.vs_released --released PYTHON TREE`` runs it beside ours; benchmarks/README.md says
how to build RELEASE_VENV and RELEASE_TREE.)

It builds the release's objects through the release's own ``train.experiment`` (the code path of
``python -m train CONFIG --cpu``): the variant is ``configs.default.default_train_config``
overwritten by ``configs/sac_manipulation.json`` ("sac") or ``configs/smm_manipulation.json``
("smm_vae": K = 4, VAEDensity 2x150 / code 128, lr 1e-2, beta 0.5, 300x300 discriminator with lr
1e-3, all SMM coefficients 1; the release ships no star-maze config, so these are its only SMM
settings), with the environment switched to ``StarEnv`` (3 halls, hall length 10, 100-step
episodes, ``max_path_length`` 100).  SAC v1 (qf, vf, target vf, TanhGaussianPolicy), net_size
300, batch 128, one update per env step.  ``RLAlgorithm.train`` is intercepted so that
``experiment`` returns the built algorithm instead of starting its own loop (whose evaluation
rollouts, tabular logging and snapshot pickling are not timed here).

Each step of an epoch is the body of the release's ``RLAlgorithm.train_online``:
``algorithm._take_step_in_env(obs)`` (policy.get_action, StarEnv.step, replay-buffer add, rollout
handling; with SMM the hook's ``_proc_observation`` / ``_get_action_and_info`` /
``_start_new_rollout`` / ``_handle_rollout_ending``) then ``algorithm._try_to_train()`` ->
``SoftActorCritic._do_training`` -> ``get_batch`` (with SMM: ``SMMHook.get_batch``, i.e. the
replay sample, ``VAEDensity.update``, the discriminator loss and Adam step and the reward shaping)
and the qf/vf/policy Adam steps and the target-vf soft update.  Like ``train_online`` each epoch
starts with ``algorithm._start_new_rollout()``; ``need_to_update_eval_statistics`` is set as the
release's per-epoch ``evaluate`` leaves it (so the first update of each epoch fills its
statistics, as in the release).  gtimer stamps, ``logger`` calls and the evaluation are left out.

Optional spec keys: "threads" (torch.set_num_threads, default 2), "omp_wait_policy" (exported as
OMP_WAIT_POLICY before torch loads; default: unset, the OpenMP runtime's own spin-then-sleep policy,
which collapses when another process holds one of the 2 cores: set "PASSIVE" there), "seed"
(numpy/torch seeds, default 0; the release's train.py sets none).

Protocol (as ``benchmarks.ab_trees``' worker): after the build (``init_s``) and the warm-up
(``learning_starts`` env steps through the same loop, which starts updating once the buffer holds
``learning_starts`` samples, then one untimed epoch with updates: ``first_epoch_s``) one JSON line
goes to stdout; then for each stdin line "epoch" one timed epoch of ``steps_per_epoch`` (env step
+ update) and one JSON line ``{"epoch_s": ...}``; any other line or EOF ends it.  Everything the
release prints goes to stderr.
"""
import copy
import json
import os
import sys
import time
import types

real_stdout = sys.stdout
sys.stdout = sys.stderr   # the release's prints and warnings go to stderr


def emit(obj):
    real_stdout.write(json.dumps(obj) + "\n")
    real_stdout.flush()


def main():
    tree = os.path.abspath(sys.argv[1])
    spec = json.loads(sys.argv[2])
    method = spec["method"]
    spe = int(spec.get("steps_per_epoch", 400))
    learning_starts = int(spec.get("learning_starts", 1000))
    seed = spec.get("seed", 0)
    assert method in ("sac", "smm_vae"), method

    threads = int(spec.get("threads", 2))
    if spec.get("omp_wait_policy"):   # e.g. "PASSIVE"; must be set before the OpenMP runtime loads
        os.environ["OMP_WAIT_POLICY"] = spec["omp_wait_policy"]

    sys.path.insert(0, tree)
    os.chdir(tree)
    import numpy as np
    import torch
    torch.set_num_threads(threads)

    # experiment_utils imports ManipulationEnv (MuJoCo, gym.envs.robotics), which the star maze
    # never uses: stand in an empty module for it so the release's train.py imports as it is.
    stub = types.ModuleType("rlkit.envs.manipulation_env")
    stub.ManipulationEnv = None
    sys.modules["rlkit.envs.manipulation_env"] = stub

    import train as release_train
    from configs.default import default_train_config
    from experiment_utils import overwrite_dict
    from rlkit.core.rl_algorithm import RLAlgorithm, set_to_train_mode

    if seed is not None:
        np.random.seed(seed)
        torch.manual_seed(seed)

    t0 = time.perf_counter()
    variant = copy.deepcopy(default_train_config)
    cfg = {"sac": "sac_manipulation.json", "smm_vae": "smm_manipulation.json"}[method]
    with open(os.path.join(tree, "configs", cfg)) as f:
        overwrite_dict(variant, json.load(f))
    variant["env_id"] = "StarEnv"
    variant["env_kwargs"] = dict(num_halls=3, hall_length=10.0, max_episode_length=100)
    overwrite_dict(variant["algo_kwargs"], dict(
        max_path_length=100,
        num_steps_per_epoch=spe,
        min_num_steps_before_training=learning_starts,
        num_updates_per_env_step=1,
        batch_size=128,
    ))
    assert variant["net_size"] == 300
    if method == "smm_vae":
        assert variant["intrinsic_reward"] == "smm" and variant["smm_kwargs"]["num_skills"] == 4
    else:
        assert variant["intrinsic_reward"] == "none"

    built = []
    orig_train = RLAlgorithm.train
    RLAlgorithm.train = lambda self, start_epoch=0: built.append(self)
    try:
        release_train.experiment(variant)   # builds env, nets, SAC (+ SMMHook), .to(device)
    finally:
        RLAlgorithm.train = orig_train
    algo = built[0]
    # What RLAlgorithm.train does before train_online, less the snapshot pickling and gtimer.
    algo.pretrain()
    algo.training_mode(False)
    algo._n_env_steps_total = 0
    init_s = time.perf_counter() - t0

    state = {"obs": None}

    def start_epoch():
        # train_online's per-epoch prologue (RLAlgorithm._start_epoch less the logger prefix).
        algo._exploration_paths = []
        algo._do_train_time = 0
        set_to_train_mode(algo.training_env)
        state["obs"] = algo._start_new_rollout()

    def steps(n):
        obs = state["obs"]
        for _ in range(n):
            obs = algo._take_step_in_env(obs)
            algo._try_to_train()
        state["obs"] = obs

    t1 = time.perf_counter()
    start_epoch()
    steps(learning_starts)                 # collection (one update at the last step, as the release)
    assert algo._can_train()
    algo.need_to_update_eval_statistics = True
    start_epoch()
    steps(spe)                              # the untimed first epoch with updates
    first_epoch_s = time.perf_counter() - t1
    emit({"init_s": init_s, "compile_s": 0.0, "first_epoch_s": first_epoch_s, "package": "released"})

    for line in sys.stdin:
        if line.strip() != "epoch":
            break
        t = time.perf_counter()
        algo.need_to_update_eval_statistics = True   # as the release's evaluate() leaves it
        start_epoch()
        steps(spe)
        emit({"epoch_s": time.perf_counter() - t})
    return 0


if __name__ == "__main__":
    sys.exit(main())
