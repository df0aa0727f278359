"""The released StarEnv's point mass, as Box2D moves it, in pure JAX (no MJX).

The authors' env (``rlkit/envs/star_env.py``) is a Box2D world: a dynamic circle (radius 0.1,
density 0.01, so mass pi * 0.1^2 * 0.01, linearDamping 10, friction 1, restitution 0.3, a "bullet")
among static convex wall polygons (friction 0.2, restitution 0), pushed by ``ApplyForceToCenter
(action)`` with actions in [-1, 1]^2 and advanced by ``world.Step(0.01, 1000, 1000)``. The force is
large for that mass, so the point moves up to Box2D's cap of 2 m per step, far more than a wall is
thick. Box2D holds such a body with continuous collision (time of impact); MJX has discrete contacts
only and lets it tunnel through, hence this step. It reproduces, for this one body, what Box2D 2.3's
``b2World::Step`` does:

1. velocity: ``v <- (v + dt * F / m) * clip(1 - dt * damping, 0, 1)`` (semi-implicit Euler, then
   the damping of the Box2D 2.3 build that pybox2d ships; later Box2D versions divide by
   ``1 + dt * damping`` instead);
2. contacts already touching (centre within ``radius + polygon skin`` of a wall): the converged
   sequential-impulse solution: the normal velocity goes to ``restitution * (-v_n)`` when the
   approach is faster than Box2D's velocity threshold (1 m/s), else to 0, and Coulomb friction
   (mixed coefficient sqrt(1 * 0.2)) takes at most ``friction * normal impulse`` off the
   tangential velocity;
3. the translation cap: ``|v| * dt <= 2`` m (Box2D scales the velocity itself);
4. the move, swept: the circle's centre travels ``v * dt`` until it comes within Box2D's time-of-impact target
   separation of a wall face or corner (swept against every face and every convex corner, so no speed
   tunnels); there Box2D's time-of-impact position correction moves it out to ``TOI_REST`` from the wall
   (Box2D iterates that correction towards its resting separation), the same contact impulse is applied, and
   the rest of the step continues with the new velocity, up to ``max_impacts`` impacts per step. A point
   pushed into a wall therefore bounces every step and hovers a little off it, as in Box2D.

Box2D's position correction and warm starting have no counterpart here: with one body and static
walls, they change where a resting contact settles by millimetres. ``benchmarks/box2d_reference``
holds trajectories of the real Box2D env that ``tests/test_point_star.py`` compares this step against.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

# Box2D 2.3's constants (b2Settings.h) and the released env's body and fixtures.
LINEAR_SLOP = 0.005
POLYGON_SKIN = 2 * LINEAR_SLOP            # b2_polygonRadius: walls are rounded by this much
MAX_TRANSLATION = 2.0                     # m per step
VELOCITY_THRESHOLD = 1.0                  # m/s: slower impacts are inelastic
RADIUS = 0.1
DENSITY = 0.01
MASS = DENSITY * math.pi * RADIUS ** 2
DAMPING = 10.0
RESTITUTION = 0.3                         # max(point 0.3, wall 0)
FRICTION = math.sqrt(1.0 * 0.2)           # sqrt(point 1.0 * wall 0.2)
DT = 0.01
CONTACT_DISTANCE = RADIUS + POLYGON_SKIN              # a contact manifold exists within this
TOI_DISTANCE = CONTACT_DISTANCE - 3 * LINEAR_SLOP     # where a swept impact stops the centre
TOI_REST = CONTACT_DISTANCE - LINEAR_SLOP            # where its position correction leaves it


@struct.dataclass
class Walls:
    """Wall faces (segments with the unit normal pointing into free space) and the free space's
    convex corners, as arrays for the swept test."""
    a: jax.Array        # (F, 2) face start
    tangent: jax.Array  # (F, 2) unit vector from start to end
    length: jax.Array   # (F,)
    normal: jax.Array   # (F, 2)
    corners: jax.Array  # (C, 2)

    @staticmethod
    def of(star) -> "Walls":
        seg = star._seg
        a = np.stack([s[0] for s in seg])
        d = np.stack([s[1] for s in seg]) - a
        length = np.linalg.norm(d, axis=1)
        corners = np.stack([s[0] for s in seg if s[3] == "side"])
        f = lambda x: jnp.asarray(x, jnp.float32)
        inward = -np.stack([s[2] for s in seg])      # Star's segments carry the normal into the wall
        return Walls(f(a), f(d / length[:, None]), f(length), f(inward), f(corners))


@struct.dataclass
class Params:
    """The body's numbers (the released env's by default)."""
    mass: float = MASS
    damping: float = DAMPING
    restitution: float = RESTITUTION
    friction: float = FRICTION
    dt: float = DT
    max_translation: float = MAX_TRANSLATION


def impulse(v, n, p: Params):
    """Box2D's converged contact impulse on velocity ``v`` against a wall of normal ``n``: restitution
    above the velocity threshold, Coulomb friction bounded by the normal impulse. Only an approaching
    velocity (v.n < 0) changes."""
    vn = v @ n
    target = jnp.where(vn < -VELOCITY_THRESHOLD, -p.restitution * vn, 0.0)
    lam = jnp.where(vn < 0, target - vn, 0.0)
    vt = v - vn * n
    speed_t = jnp.linalg.norm(vt)
    keep = jnp.where(speed_t > 0, jnp.maximum(speed_t - p.friction * lam, 0.0) / jnp.maximum(speed_t, 1e-12),
                     1.0)
    return jnp.where(vn < 0, vt * keep + target * n, v)


def _face_distance(w: Walls, x):
    """Signed distance of x from each face's line, and whether x projects onto the face."""
    rel = x - w.a
    u = jnp.sum(rel * w.tangent, -1)
    dist = jnp.sum(rel * w.normal, -1)
    return dist, (u >= 0) & (u <= w.length)


def _contact_impulses(w: Walls, x, v, p: Params):
    """Step 2: every face and corner within CONTACT_DISTANCE of x, in turn."""
    dist, on = _face_distance(w, x)
    touching = on & (dist <= CONTACT_DISTANCE) & (dist >= -RADIUS)
    for i in range(w.a.shape[0]):
        v = jnp.where(touching[i], impulse(v, w.normal[i], p), v)
    rel = x - w.corners
    cd = jnp.linalg.norm(rel, axis=-1)
    cn = rel / jnp.maximum(cd, 1e-9)[:, None]
    for i in range(w.corners.shape[0]):
        v = jnp.where(cd[i] <= CONTACT_DISTANCE, impulse(v, cn[i], p), v)
    return v


def _first_impact(w: Walls, x, d):
    """Earliest fraction t in [0, 1] of the move x -> x + d at which the centre comes within
    TOI_DISTANCE of a face or a corner, and the wall normal there (t = inf: no impact)."""
    inf = jnp.float32(jnp.inf)
    dist, _ = _face_distance(w, x)
    dn = w.normal @ d
    t_face = jnp.maximum((dist - TOI_DISTANCE) / jnp.where(dn < 0, -dn, 1.0), 0.0)
    hit = x + t_face[:, None] * d
    u = jnp.sum((hit - w.a) * w.tangent, -1)
    ok = (dn < -1e-7) & (dist >= -RADIUS) & (u >= 0) & (u <= w.length) & (t_face <= 1.0)
    t_face = jnp.where(ok, t_face, inf)
    f = x - w.corners
    A = jnp.maximum(d @ d, 1e-12)
    B = f @ d
    C = jnp.sum(f * f, -1) - TOI_DISTANCE ** 2
    disc = B * B - A * C
    t_corner = jnp.where(C <= 0, 0.0, (-B - jnp.sqrt(jnp.maximum(disc, 0.0))) / A)
    ok = (B < 0) & (disc >= 0) & (t_corner <= 1.0)
    t_corner = jnp.where(ok, jnp.maximum(t_corner, 0.0), inf)
    i_f, i_c = jnp.argmin(t_face), jnp.argmin(t_corner)
    tf, tc = t_face[i_f], t_corner[i_c]
    at = x + jnp.minimum(tc, 1.0) * d - w.corners[i_c]
    n_corner = at / jnp.maximum(jnp.linalg.norm(at), 1e-9)
    return jnp.minimum(tf, tc), jnp.where(tf <= tc, w.normal[i_f], n_corner)


def step(w: Walls, x, v, action, p: Params = Params(), max_impacts: int = 4):
    """One ``world.Step(dt)`` of the point at ``x`` with velocity ``v`` under force ``action``
    (N, in [-1, 1]^2); returns the new (x, v)."""
    v = (v + p.dt / p.mass * action) * jnp.clip(1.0 - p.dt * p.damping, 0.0, 1.0)
    v = _contact_impulses(w, x, v, p)
    move = jnp.linalg.norm(v) * p.dt
    v = v * jnp.where(move > p.max_translation, p.max_translation / jnp.maximum(move, 1e-12), 1.0)
    left = jnp.float32(p.dt)          # time of this step not yet travelled
    for _ in range(max_impacts):
        d = v * left
        t, n = _first_impact(w, x, d)
        hit = t <= 1.0
        x = x + jnp.minimum(t, 1.0) * d + jnp.where(hit, TOI_REST - TOI_DISTANCE, 0.0) * n
        v = jnp.where(hit, impulse(v, n, p), v)
        left = jnp.where(hit, left * (1.0 - t), 0.0)
    return x, v
