"""The paper's two-state MDP (Fig. 5, App. C.2).

States A (0) and B (1). In A, action 0 stays with probability 0.5 (else moves to B) and action 1
moves to B; in B, action 0 stays and action 1 moves to A. The agent's one continuous action in
[-1, 1] picks action 1 when a > 0. Uniform random actions visit A 40% and B 60% of the time; the
best state marginal is 50/50, which no reward on states can produce (App. C.2) but SMM reaches.
Observation: one-hot state. There is no environment reward (p* is uniform).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

import envs as _envs

# P[s, a, s']: transition probabilities.
TRANSITIONS = np.array([
    [[0.5, 0.5], [0.0, 1.0]],   # A: action 0 stays w.p. 0.5, action 1 -> B
    [[0.0, 1.0], [1.0, 0.0]],   # B: action 0 stays, action 1 -> A
], dtype=np.float64)


def state_marginal(p1, episode_length: int | None = None, start: int = 0) -> np.ndarray:
    """Exact state marginal [P(A), P(B)] for a policy taking action 1 w.p. ``p1[s]`` in state s.

    With ``episode_length=None`` it is the stationary distribution; otherwise the average over the
    states s_1..s_T reached by the T steps of an episode started in ``start`` (what the trainer sees).
    """
    p1 = np.broadcast_to(np.asarray(p1, np.float64), (2,))
    pi = np.stack([1.0 - p1, p1], axis=1)                       # pi[s, a]
    m = np.einsum("sa,sat->st", pi, TRANSITIONS)                # M[s, s']
    if episode_length is None:
        w, v = np.linalg.eig(m.T)
        v = np.real(v[:, np.argmin(np.abs(w - 1.0))])
        return v / v.sum()
    d = np.eye(2)[start]
    total = np.zeros(2)
    for _ in range(episode_length):
        d = d @ m
        total += d
    return total / episode_length


class TwoState(Env):
    """Fig. 5's MDP as a brax env; see the module docstring."""

    # The trainer's defaults on this env (dotted config keys; smm_jax.configure applies them):
    # one skill (Fig. 5 is about the state marginal of one policy), one bin per state, small nets.
    DEFAULTS = {"smm.num_skills": 1, "smm.reward_scale": 1.0, "density.bin_width": 1.0,
                "train.total_env_steps": 20_000, "sac.hidden": (64, 64), "smm.disc_hidden": (64, 64)}
    num_goals = 0

    def __init__(self, episode_length: int = 100, start_state: int = 0):
        _envs.check("two_state", "episode_length", isinstance(episode_length, int) and episode_length >= 1,
                    "an integer >= 1")
        _envs.check("two_state", "start_state", start_state in (0, 1), "0 (A) or 1 (B)")
        self.default_episode_length = episode_length
        self.start_state = start_state
        self.density_axes = (0, 1)
        self.density_bounds = ((0.0, 2.0), (0.0, 2.0))
        self._p = jnp.asarray(TRANSITIONS, jnp.float32)

    def _obs(self, s):
        return jax.nn.one_hot(s, 2, dtype=jnp.float32)

    def reset(self, rng: jax.Array) -> State:
        s = jnp.asarray(self.start_state, jnp.int32)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=s, obs=self._obs(s), reward=zero, done=zero,
                     metrics={"goal": -jnp.ones((), jnp.float32), "state": s.astype(jnp.float32)},
                     info={"rng": rng})

    def step(self, state: State, action: jax.Array) -> State:
        rng, key = jax.random.split(state.info["rng"])
        a = (action[0] > 0).astype(jnp.int32)
        s = state.pipeline_state
        s_next = jax.random.bernoulli(key, self._p[s, a, 1]).astype(jnp.int32)
        metrics = dict(state.metrics, state=s_next.astype(jnp.float32))
        return state.replace(pipeline_state=s_next, obs=self._obs(s_next), reward=jnp.zeros((), jnp.float32),
                             done=jnp.zeros((), jnp.float32), metrics=metrics,
                             info=dict(state.info, rng=rng))

    @property
    def observation_size(self) -> int:
        return 2

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"
