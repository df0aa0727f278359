"""Fig. 2c (section 4, Question 3; App. D.2): goals on the table found at test time.

SAC and SMM (K = 4 and 8) are trained on the same p* (``--env fetch``, the default: gym's Fetch arm
with the released code's shaped terms, -20 * 1(block off the table, which ends the episode) + 0.1 *
1(gripper within 0.1 m of the block) - 0.1 ||a||^2; ``--env fetch_table``: our light two-finger
gripper with App. D.2's formula). Then, for goals g drawn uniformly on the table (the same goals for
every method and seed), each trained agent looks for g in a number of episodes and we record the
episode in which the block first came within the goal's radius (fetch: 0.1 m; fetch_table: 0.05 m).

Goals a block already holds at its start are drawn again, as the release's goal sampler does
(``--keep-solved-goals`` keeps them); the table says how many draws that rejected.

``--adaptation posterior`` (the released code's test protocol, the default): no gradient updates;
each episode draws z from the p(z) posterior of the episodes before it (``update_p_z_prior_coeff``
1). Each method gets two rows from the same trained agents: the trained policy alone (the release's
default ``test_no_ha``), and with historical averaging (``test_ha``, the row marked "+ HA"): an
episode's actor is the trained policy with probability ``--on-policy-prob`` (0.1), else one drawn
uniformly from 10 policies, the trained one and the 9 newest of the snapshots that training takes
every 1/20 of the epochs (the release saves one every 50 of its 1000 epochs and draws 9 of them,
recent ones more often, plus the final one).
``--adaptation finetune``: SAC updates on the sparse reward ``--finetune-reward-scale`` *
1(||s_obj - g|| < radius) alone (no SMM terms, fresh replay buffer, z from the uniform p(z)), with
``--finetune-updates`` updates per env step. One program per method: train (seeds vmapped), then
every (seed, goal) pair (vmapped; the goal is a traced input through ``env.with_goal``).
"""
from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments import command_line, engine, fetch_plots, report
from experiments.fetch_report import (RAW, goal_radius, goals_of, load_raw, save_raw,  # noqa: F401
                                      solved_at_start, table_header, table_rows)
from smm_jax import adapt, default_config, override
from smm_jax.env_spec import spec_of
from smm_jax.methods import SAC_REWARD
from smm_jax.train import make_env, make_train

SCALES = {
    "smoke": {"epochs": 2, "num_envs": 8, "steps_per_epoch": 160, "learning_starts": 80, "batch": 32,
              "hidden": (32, 32), "vae": (32, 8), "updates_per_env_step": 0.125, "goals": 3, "episodes": 4,
              "skills": (4,), "episode_length": 20},
    # the release's budget: 1000 epochs of 1000 env steps, 1 update per env step, 50-step episodes
    "paper": {"epochs": 1000, "num_envs": 10, "steps_per_epoch": 1000, "learning_starts": 1000, "batch": 128,
              "hidden": (300, 300), "vae": (150, 128), "updates_per_env_step": 1.0, "goals": 50,
              "episodes": 100,
              "skills": (4, 8), "episode_length": 50},
}
SEEDS = {"smoke": 1, "paper": 20}
ENVS = ("fetch", "fetch_table")
ADAPTATIONS = ("posterior", "finetune")
SAC = {"smm.num_skills": 1, **SAC_REWARD}
MARKS = (10, 50, 100)          # "goals found within N episodes" columns
GOAL_EPS = 0.05                # fetch_table's goal radius (fetch: its distance_threshold, 0.1)
SNAPSHOTS = 20                 # training takes a policy snapshot every epochs / SNAPSHOTS epochs
ON_POLICY_PROB = 0.1           # the release's test_ha: the trained policy acts in this share of episodes
# the release's test_ha: num_historical_policies (9 snapshots + the trained one)
TEST_POLICIES = 10
HA = " + HA"                   # the row suffix of the test with historical averaging
FINETUNE_REWARD_SCALE = 1.0    # finetune: the sparse goal reward's scale, whatever training used
FINETUNE_UPDATES = 1           # finetune: gradient updates per env step


def q_input(cfg, env) -> str:
    """What q(s|z) sees under ``cfg``, in words, for the report."""
    axes = spec_of(cfg, env).axes
    if axes == tuple(range(env.observation_size)):
        return "the whole observation"
    return "the block xyz" if axes == (3, 4, 5) else f"observation axes {list(axes)}"


def goal_config(cfg):
    """The test task of a training config: the env's goal reward (fetch_table: radius GOAL_EPS)."""
    over = {"env.task": "goal"}
    if cfg.env.name == "fetch_table":
        over["env.goal_eps"] = GOAL_EPS
    return override(cfg, over)


def finetune_config(cfg, episodes: int, num_envs: int = 1, reward_scale: float = FINETUNE_REWARD_SCALE,
                    updates: int = FINETUNE_UPDATES):
    """cfg for goal fine-tuning: the env's sparse goal reward alone, times ``reward_scale``, with
    ``updates`` gradient updates per env step (smm_jax.adapt's overrides)."""
    over = adapt.finetune_overrides(cfg, episodes, num_envs, make_env(cfg).default_episode_length)
    return override(goal_config(cfg), {**over, "smm.reward_scale": reward_scale,
                                       "train.updates_per_env_step": updates,
                                       # q(s|z) is unused at c_state = 0: skip the VAE
                                       "density.kind": "histogram"})


def make_adaptation(cfg, args, goal_env):
    """``adapt_to(trained, goal, key) -> {row suffix: (first_success, final p(z) max)}`` for
    ``args.adaptation`` (posterior: "" the trained policy alone, " + HA" historical averaging, with
    the same key); ``goal`` may be traced. ``goal_env``: ``make_env(goal_config(cfg))``, built once
    for all methods (they differ in SAC and SMM settings, not in the env)."""
    E = args.episodes
    if args.adaptation == "posterior":
        spec = spec_of(cfg, goal_env)

        def adapt_to(trained, goal, key):
            out = {}
            for row, prob in (("", 1.0), (HA, args.on_policy_prob)):
                search = adapt.make_goal_search(cfg, goal_env.with_goal(goal), E, on_policy_prob=prob,
                                                num_policies=TEST_POLICIES, spec=spec)
                first, _, p_z = search(trained, key)
                out[row] = (first, p_z[-1].max())
            return out
        return adapt_to
    ft_cfg = finetune_config(cfg, E, reward_scale=args.finetune_reward_scale, updates=args.finetune_updates)

    def adapt_to(trained, goal, key):
        train = make_train(ft_cfg, goal_env.with_goal(goal))
        ts = adapt.graft(train.init(key), trained, jnp.zeros_like(trained.z_logits), key)
        ts, m = jax.lax.scan(lambda s, _: train.epoch(s), ts, None, length=train.num_epochs)
        return {"": (adapt.first_success(m["goal_hits"][:, 0], E), jax.nn.softmax(ts.z_logits).max())}
    return adapt_to


def prepare_method(cfg, goals: np.ndarray, args, goal_env) -> dict:
    """Compiles training ``args.seeds`` agents of ``cfg`` and the test on every goal as one program
    (methods compile at once in threads; their tracing takes turns)."""
    train = make_train(cfg)
    adapt_to = make_adaptation(cfg, args, goal_env)
    goals_j = jnp.asarray(goals)

    def one_seed(key):
        k_train, k_test = jax.random.split(key)
        ts, m = train(k_train)
        rows = jax.vmap(lambda g, k: adapt_to(ts, g, k))(goals_j, jax.random.split(k_test, len(goals)))
        return rows, m["r_env"]

    keys = engine.seed_keys(args.seeds, args.first_seed)
    t0 = time.perf_counter()
    with engine.TRACING:    # one trace at a time (not thread-safe); the compiles run in parallel
        lowered = jax.jit(jax.vmap(one_seed), compiler_options=train.compiler_options).lower(keys)
    compiled = lowered.compile()
    return {"compiled": compiled, "keys": keys, "compile_s": time.perf_counter() - t0, "cfg": cfg}


def execute_method(p: dict, goals: int, episodes: int, log) -> dict:
    """Runs a prepared method: {row suffix: its result} (the rows share the training and its costs)."""
    t0 = time.perf_counter()
    rows, r_env = jax.tree.map(np.asarray, jax.block_until_ready(p["compiled"](p["keys"])))
    run_s = time.perf_counter() - t0
    log(f"  compile {p['compile_s']:.1f} s, run {run_s:.1f} s")
    T = p["cfg"].env.kwargs()["episode_length"]
    return {row: {"first": first, "pz_max": pz, "r_env": r_env, "compile_s": p["compile_s"], "run_s": run_s,
                  "env_steps": p["cfg"].train.total_env_steps + len(rows) * goals * episodes * T}
            for row, (first, pz) in rows.items()}


def base_config(sc: dict, epochs: int, env: str = "fetch"):
    """The training config of a scale (before a method's overrides)."""
    h = list(sc["hidden"])
    return override(default_config(env, "smm"), {
        "env.episode_length": sc["episode_length"],
        "train.num_envs": sc["num_envs"], "train.steps_per_epoch": sc["steps_per_epoch"],
        "train.total_env_steps": sc["steps_per_epoch"] * epochs,
        "train.learning_starts": sc["learning_starts"],
        "train.batch_size": sc["batch"], "train.updates_per_env_step": sc["updates_per_env_step"],
        "smm.history_every_epochs": max(1, epochs // SNAPSHOTS),
        "sac.hidden": h, "smm.disc_hidden": h, "density.vae_hidden": sc["vae"][0],
        "density.vae_code": sc["vae"][1]})


def methods_of(skills) -> dict:
    """Method name -> config overrides: SAC, then SMM with each K of ``skills``."""
    return {"SAC": SAC, **{f"SMM K={k}": {"smm.num_skills": k} for k in skills}}


def parse(argv):
    def extra(p):
        p.add_argument("--env", choices=ENVS, default="fetch", help="fetch: gym's Fetch arm (default); "
                       "fetch_table: the light two-finger gripper")
        p.add_argument("--adaptation", choices=ADAPTATIONS, default="posterior",
                       help="posterior: the released test protocol, no updates (default); finetune: SAC "
                            "updates")
        p.add_argument("--on-policy-prob", type=float, default=ON_POLICY_PROB, metavar="P",
                       help="posterior, the '+ HA' rows: share of episodes the trained policy acts in, the "
                            "rest one of the newest snapshots or it (default %(default)g, the release's "
                            "test_ha)")
        p.add_argument("--goals", type=int, default=None, metavar="N",
                       help="number of test goals (default: the scale's, 50 at paper scale)")
        p.add_argument("--episodes", type=int, default=None, metavar="E",
                       help="test episodes per goal (default: the scale's, 100 at paper scale)")
        p.add_argument("--skills", type=int, nargs="+", default=None, metavar="K",
                       help="SMM's numbers of skills, one method each (default: the scale's, 4 8 at paper "
                            "scale)")
        p.add_argument("--keep-solved-goals", action="store_true",
                       help="keep goals the block holds at its start (default: draw them again, as released)")
        p.add_argument("--finetune-reward-scale", type=float, default=FINETUNE_REWARD_SCALE, metavar="S",
                       help="finetune: scale of the sparse goal reward (default %(default)g)")
        p.add_argument("--finetune-updates", type=int, default=FINETUNE_UPDATES, metavar="U",
                       help="finetune: gradient updates per env step (default %(default)s)")

    args = command_line.parse_args("fetch_goals", __doc__, argv, SEEDS, extra)
    if not 0.0 <= args.on_policy_prob <= 1.0:
        args.parser.error(f"--on-policy-prob must be in [0, 1]; got {args.on_policy_prob:g}")
    if not args.finetune_reward_scale > 0:
        args.parser.error(f"--finetune-reward-scale must be > 0; got {args.finetune_reward_scale:g}")
    sc = args.sc = SCALES[args.scale]          # the scale's settings; the options below override them
    args.epochs = args.epochs or sc["epochs"]
    args.skills = tuple(args.skills or sc["skills"])
    if min(args.skills) < 2:
        args.parser.error(f"--skills must be >= 2 each (SAC is K = 1); got {list(args.skills)}")
    for name in ("goals", "episodes"):
        if getattr(args, name) is None:
            setattr(args, name, sc[name])
        elif getattr(args, name) < 1:
            args.parser.error(f"--{name} must be >= 1; got {getattr(args, name)}")
    if args.finetune_updates < 0:
        args.parser.error(f"--finetune-updates must be >= 0; got {args.finetune_updates}")
    return args


def main(argv=None):
    args = parse(argv)
    base = command_line.with_sets(args, base_config(args.sc, args.epochs, args.env))
    methods = command_line.select_groups(args, methods_of(args.skills))
    goal_env = make_env(goal_config(base))
    goals, rejected = goals_of(goal_env, args.goals, redraw=not args.keep_solved_goals)
    at_start = solved_at_start(goal_env, goals)
    E = args.episodes
    radius = goal_radius(goal_env)
    marks = sorted({m for m in MARKS if m <= E} | {E})   # and the whole budget
    test = (f"the released test protocol: {E} episodes, no updates, z from the p(z) posterior (coeff 1), the "
            f"trained policy alone (rows '{HA.strip()}': in {args.on_policy_prob:g} of the episodes, else "
            "one of "
            f"{TEST_POLICIES} policies, it and the newest snapshots)"
            if args.adaptation == "posterior" else
            f"fine-tuning on {args.finetune_reward_scale:g} * 1(||block - g|| < {radius:g}) for {E} "
            "episodes, 1 env, "
            f"{args.finetune_updates} update(s) per step")
    rep = report.Report(
        args, f"Fig. 2c: {args.env}, fraction of goals found vs test episodes",
        "SMM explores the table and finds most goals quickly; SAC, trained on the same p*, fails to find "
        "over 70% of them within 100 episodes.",
        f"{args.env}, {base.env.kwargs()['episode_length']}-step episodes; training: {args.epochs} epochs of "
        f"{base.train.steps_per_epoch} "
        f"env steps ({base.train.num_envs} envs, {base.train.updates_per_env_step:g} updates per env step, "
        f"nets {list(base.sac.hidden)}, "
        f"VAE density {[base.density.vae_hidden, base.density.vae_code]} on {q_input(base, goal_env)}, "
        "reward scale "
        f"{base.smm.reward_scale:g}); "
        "then for each of "
        f"{len(goals)} goals (uniform on the table, fixed across methods and seeds; {rejected} draws within "
        f"{radius:g} m of the block's start drawn again, {at_start.mean():.0%} kept there) {test}; 'found at "
        "N' = fraction of (seed, goal) pairs whose "
        f"block came within {radius:g} m of the goal within N episodes.")
    log = lambda s: print(s, file=sys.stderr, flush=True)
    results = {}

    def write(partial):
        rep.write(table_header(marks), table_rows(results, marks), partial=partial, notes=[
            f"found = block centre within {radius:g} m of the goal at any step; a goal not found counts as "
            f"> {E} episodes (the budget); {int(at_start.sum())} of {len(goals)} goals hold at the start",
            "max p(z): the largest skill probability after the last test episode (1/K: unmoved), mean over "
            "pairs",
            "r_env: the env's p* reward per step in training's last epoch",
            "intervals: bootstrap over seeds of the per-seed fraction of goals found (one seed: no interval)",
            f"env steps count training and the test ({len(goals)} goals x {E} episodes per seed)",
            f"plots: {rep.png.name} (found vs episodes), fetch_goals_scatter.png (goals coloured by episodes "
            "to find)",
            f"per-seed results: {RAW} (per method: first = episode of first success, (seeds, goals); r_env, "
            "(seeds, epochs)), from which a table of runs made apart can be merged"])
        if results:
            fetch_plots.plot(results, goals, E, rep.png, args.env,
                             f"{args.env} goals ({args.scale} scale, {args.seeds} seeds)")
            save_raw(results, args.out / RAW, goals)

    compiled = engine.compiled_in_order(
        list(methods), lambda lab: prepare_method(override(base, methods[lab]), goals, args, goal_env),
        args.compile_workers)
    for lab, p in compiled:
        log(f"fetch_goals: {lab}")
        rows = execute_method(p, len(goals), E, log)
        del p
        results.update({lab + row: r for row, r in rows.items()})
        r = rows[""]
        rep.compile_s += r["compile_s"]
        rep.run_s += r["run_s"]
        rep.env_steps += args.seeds * r["env_steps"]
        rep.runs += args.seeds
        write(partial=lab != list(methods)[-1])
    print(rep.md)
    return rep.md


if __name__ == "__main__":
    main()
