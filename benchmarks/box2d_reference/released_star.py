"""Reference measurements of the released StarEnv point mass, with the real Box2D physics.

This is a measurement tool, not part of the package. It rebuilds the Box2D world of
``rlkit/envs/star_env.py`` in RLAgent/state-marginal-matching (the paper's released code) so that
our JAX point-mass env can be checked against what the original physics actually does:

* world: gravity 0; centre radius 2, hall width 1, end-cap depth 1/2; hall i points at angle
  2*pi*i/n. Static bodies (default fixture settings: density 0, friction 0.2, restitution 0):
  n "between-hall" quads, each spanning the upper side of hall i and the lower side of hall i+1
  from radius 2 out to 2+L, and n end caps filling the last 1/2 of each hall.
* point: dynamic circle of radius 0.1, density 0.01 (mass = 0.01*pi*0.1^2 ~ 3.1e-4), friction 1.0,
  restitution 0.3, linearDamping 10, fixedRotation, bullet.
* step: ApplyForceToCenter(action, wake=True); Step(dt=0.01, 1000 velocity iters, 1000 position
  iters); ClearForces. Goal test: |goal - pos| < 0.5 with goal i at radius 2+L-0.5 on hall i's axis.
* reset: the released env only sets ``position = (0, 0)``; the body's velocity (and the world's
  contact cache) carries over from the previous episode. ``reset(carry_velocity=True)`` reproduces
  that; ``carry_velocity=False`` also zeroes the velocity.

It needs Box2D (pybox2d 2.3.x), which is NOT a dependency of this project; see README.md in this
folder for the venv it was run in. Run:  python released_star.py [--out DIR]
"""

import argparse
import json
import os

import numpy as np
import Box2D
from Box2D.b2 import circleShape, fixtureDef, polygonShape

CENTRE_R = 2.0
HALL_W = 1.0
CAP = 1.0          # the cap polygon spans the last CAP/2 of the hall
RADIUS = 0.1
GOAL_R = HALL_W / 2.0
DT = 0.01


def _rot(a):
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


class StarWorld:
    """The released env's Box2D world, stepped the same way."""

    def __init__(self, num_halls=3, hall_length=10.0):
        self.n, self.L = num_halls, float(hall_length)
        self.world = Box2D.b2World(gravity=(0, 0))
        step = 2.0 * np.pi / num_halls
        h = 0.5 * HALL_W
        far = CENTRE_R + self.L
        # hall-frame rectangle of each hall's side walls: [inner-upper, outer-upper, outer-lower, inner-lower]
        side = np.array([[CENTRE_R, h], [far, h], [far, -h], [CENTRE_R, -h]])
        sides = [side @ np.linalg.matrix_power(_rot(step), i).T for i in range(num_halls)]
        self.wall_polys = []
        for i in range(num_halls):
            j = (i + 1) % num_halls
            self.wall_polys.append(np.array([sides[i][0], sides[i][1], sides[j][2], sides[j][3]]))
        cap = np.array([[far - 0.5 * CAP, -h], [far, -h], [far, h], [far - 0.5 * CAP, h]])
        for i in range(num_halls):
            self.wall_polys.append(cap @ np.linalg.matrix_power(_rot(step), i).T)
        for poly in self.wall_polys:
            self.world.CreateStaticBody(shapes=polygonShape(vertices=poly.tolist()))
        self.point = self.world.CreateDynamicBody(
            position=(0, 0), angle=0.0, fixedRotation=True, linearDamping=10.0,
            fixtures=fixtureDef(shape=circleShape(radius=RADIUS, pos=(0, 0)),
                                density=0.01, friction=1.0, restitution=0.3))
        self.point.bullet = True
        gd = CENTRE_R + self.L - 0.5 * CAP
        self.angles = np.array([step * i for i in range(num_halls)])
        self.goals = np.stack([gd * np.cos(self.angles), gd * np.sin(self.angles)], 1)
        # free space: the centre polygon plus each hall's open part (before the cap), hall frames
        self.centre_poly = np.concatenate([[s[3], s[0]] for s in sides])  # CCW
        self.hall_end = far - 0.5 * CAP

    # --- env API -----------------------------------------------------------------------------
    def reset(self, pos=(0.0, 0.0), carry_velocity=True):
        self.point.position = tuple(float(p) for p in pos)
        if not carry_velocity:
            self.point.linearVelocity = (0.0, 0.0)
        return self.pos()

    def step(self, action):
        self.point.ApplyForceToCenter([float(a) for a in action], wake=True)
        self.world.Step(DT, 1000, 1000)
        self.world.ClearForces()
        return self.pos()

    def pos(self):
        return np.array(self.point.position, dtype=np.float64)

    def vel(self):
        return np.array(self.point.linearVelocity, dtype=np.float64)

    def goal_hit(self, p):
        d = np.linalg.norm(self.goals - p, axis=1)
        return int(np.argmin(d)) if d.min() < GOAL_R else -1

    # --- geometry checks ---------------------------------------------------------------------
    def outside_free(self, p):
        """Distance of the centre p outside the free region (0 if inside it)."""
        best = _dist_convex(p, self.centre_poly)
        for a in self.angles:
            x, y = _rot(-a) @ p
            dx = max(CENTRE_R - x, 0.0, x - self.hall_end)
            dy = max(abs(y) - 0.5 * HALL_W, 0.0)
            best = min(best, float(np.hypot(dx, dy)))
        return best

    def wall_clearance(self, p):
        """Distance from the centre p to the nearest wall polygon (0 if inside one)."""
        return min(_dist_convex(p, poly) for poly in self.wall_polys)


def _dist_convex(p, poly):
    """Distance from p to a convex polygon (any winding); 0 inside."""
    poly = np.asarray(poly, dtype=np.float64)
    e = np.roll(poly, -1, 0) - poly
    cr = e[:, 0] * (p[1] - poly[:, 1]) - e[:, 1] * (p[0] - poly[:, 0])
    if np.all(cr >= 0) or np.all(cr <= 0):
        return 0.0
    t = np.clip(np.sum((p - poly) * e, 1) / np.sum(e * e, 1), 0, 1)
    return float(np.min(np.linalg.norm(poly + t[:, None] * e - p, axis=1)))


def rollout(w, actions, start=(0.0, 0.0), carry_velocity=True):
    """Positions/velocities (T+1, 2) and goal index per step (T,) for one action sequence."""
    P, V, G = [w.reset(start, carry_velocity)], [w.vel()], []
    for a in actions:
        p = w.step(a)
        P.append(p)
        V.append(w.vel())
        G.append(w.goal_hit(p))
    return np.array(P), np.array(V), np.array(G)


def random_stats(num_halls, hall_length, episodes=1000, T=100, seed=0, carry_velocity=True):
    acts = np.random.RandomState(seed).uniform(-1, 1, (episodes, T, 2)).astype(np.float32)
    w = StarWorld(num_halls, hall_length)
    hit, moves, final, hall_hits, goal_steps, out_max = [], [], [], np.zeros(num_halls, int), [], 0.0
    for ep in range(episodes):
        P, V, G = rollout(w, acts[ep], carry_velocity=carry_velocity)
        hit.append(bool((G >= 0).any()))
        for g in set(G[G >= 0].tolist()):
            hall_hits[g] += 1
        goal_steps.append(int((G >= 0).sum()))
        moves.append(np.linalg.norm(np.diff(P, axis=0), axis=1))
        final.append(np.linalg.norm(P[-1]))
        out_max = max(out_max, max(w.outside_free(p) for p in P))
    moves = np.concatenate(moves)
    return dict(num_halls=num_halls, hall_length=hall_length, episodes=episodes, steps=T, seed=seed,
                carry_velocity=carry_velocity,
                goal_episode_share=float(np.mean(hit)),
                goal_episode_share_per_hall=(hall_hits / episodes).tolist(),
                mean_goal_steps_per_episode=float(np.mean(goal_steps)),
                median_step_move=float(np.median(moves)), max_step_move=float(moves.max()),
                mean_step_move=float(moves.mean()),
                mean_final_dist=float(np.mean(final)), max_final_dist=float(np.max(final)),
                max_outside_free=float(out_max))


def push(num_halls, hall_length, action, T, start=(0.0, 0.0)):
    w = StarWorld(num_halls, hall_length)
    P, V, G = rollout(w, np.tile(np.asarray(action, np.float32), (T, 1)), start, carry_velocity=False)
    return w, P, V, G


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.dirname(os.path.abspath(__file__)))
    args = ap.parse_args()
    S = {"box2d_version": Box2D.__version__,
         "b2_maxTranslation": Box2D.b2_maxTranslation, "b2_linearSlop": Box2D.b2_linearSlop,
         "b2_polygonRadius": Box2D.b2_polygonRadius, "b2_velocityThreshold": Box2D.b2_velocityThreshold}
    r = lambda a: np.round(np.asarray(a, dtype=np.float64), 6).tolist()

    # 1. random-action episodes
    S["random"] = []
    for n, L in [(3, 5), (3, 10), (3, 15), (3, 20), (5, 10)]:
        for carry in (True, False):
            s = random_stats(n, L, carry_velocity=carry)
            S["random"].append(s)
            print(f"random n={n} L={L:>2} carry_v={carry!s:5}: goal share {s['goal_episode_share']:.3f} "
                  f"(per hall {np.round(s['goal_episode_share_per_hall'], 3).tolist()}), "
                  f"step move median {s['median_step_move']:.4f} max {s['max_step_move']:.4f}, "
                  f"mean final dist {s['mean_final_dist']:.3f}, max outside free {s['max_outside_free']:.2e}")

    # 2. constant full push along hall 0 (L=10)
    w, P, V, G = push(3, 10, (1, 0), 300)
    first = int(np.argmax(G >= 0)) + 1 if (G >= 0).any() else None
    S["push_x"] = dict(action=[1, 0], hall_length=10, first_goal_step=first,
                       positions_first15=r(P[1:16]), velocities_first15=r(V[1:16]),
                       max_axis_dist=float(P[:, 0].max()), final_pos=r(P[-1]), final_vel=r(V[-1]),
                       cap_face=CENTRE_R + 10 - 0.5 * CAP,
                       rest_axis_dist=float(P[-1, 0]), rest_axis_vel=float(V[-1, 0]),
                       axis_positions_first40=r(P[1:41, 0]), axis_velocities_first40=r(V[1:41, 0]),
                       max_wall_penetration=float(RADIUS - min(w.wall_clearance(p) for p in P)))
    print(f"push (1,0) L=10: first goal step {first}; max x {P[:, 0].max():.6f} (cap face 11.5, minus r = "
          "11.4); "
          f"final pos {r(P[-1])} vel {r(V[-1])}")
    print("  first 15 positions x:", np.round(P[1:16, 0], 4).tolist())
    print("  first 15 velocities x:", np.round(V[1:16, 0], 3).tolist())

    # 3. diagonal and hall-1 pushes, 30 steps
    for key, a in [("push_diag", (1, 1)), ("push_hall1", (np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3))),
                   ("push_hall1_fullforce", (-1 / np.sqrt(3), 1.0))]:
        w, P, V, G = push(3, 10, a, 30)
        S[key] = dict(action=r(a), hall_length=10, positions=r(P[1:31]), velocities=r(V[1:31]),
                      goal_steps=[int(i + 1) for i in np.nonzero(G >= 0)[0]])
        print(f"{key} {np.round(a, 4).tolist()}: pos after 1,2,5,10,20,30 steps:",
              [r(P[k]) for k in (1, 2, 5, 10, 20, 30)])

    # 4. 72 directions at full per-axis force, 300 steps, from rest at the origin
    res = []
    w = StarWorld(3, 10)
    for k in range(72):
        t = 2 * np.pi * k / 72
        a = np.array([np.cos(t), np.sin(t)]) / max(abs(np.cos(t)), abs(np.sin(t)))
        P, V, G = rollout(w, np.tile(a.astype(np.float32), (300, 1)), carry_velocity=False)
        res.append(dict(deg=5 * k, max_dist=float(np.linalg.norm(P, axis=1).max()),
                        final=r(P[-1]), max_outside_free=float(max(w.outside_free(p) for p in P)),
                        min_wall_clearance=float(min(w.wall_clearance(p) for p in P)),
                        goal_steps=int((G >= 0).sum())))
    esc = [x for x in res if x["max_outside_free"] > 0]
    S["directions72"] = dict(hall_length=10, steps=300, results=res,
                             max_dist=max(x["max_dist"] for x in res), escapes=esc,
                             min_wall_clearance=min(x["min_wall_clearance"] for x in res),
                             reached_goal=[x["deg"] for x in res if x["goal_steps"] > 0])
    print(f"72 directions: max dist {S['directions72']['max_dist']:.5f}, escapes {len(esc)}, "
          f"min centre-wall clearance {S['directions72']['min_wall_clearance']:.5f}, "
          f"reach a goal: {S['directions72']['reached_goal']}")

    # 5. velocity in free space (L=100)
    w, P, V, G = push(3, 100, (1, 0), 40)
    m = w.point.mass
    v, pred, v2, pred_div = 0.0, [], 0.0, []
    for _ in range(40):
        # Box2D 2.3.0-style damping, which this build turns out to use: v <- (v + dt*F/m) * (1 - dt*c)
        v = min((v + DT * 1.0 / m) * (1 - DT * 10.0), Box2D.b2_maxTranslation / DT)
        pred.append(v)
        # the later-Box2D form v <- (v + dt*F/m) / (1 + dt*c), for comparison (does NOT match)
        v2 = min((v2 + DT * 1.0 / m) / (1 + DT * 10.0), Box2D.b2_maxTranslation / DT)
        pred_div.append(v2)
    S["free_velocity"] = dict(mass=m,
                              terminal_uncapped=1.0 / (m * 10.0),
                              terminal_uncapped_clamp_form=(1.0 / m) * (1 - DT * 10.0) / (DT * 10.0),
                              steps={k: dict(vx=V[k, 0], predicted_mul=pred[k - 1],
                                             predicted_div=pred_div[k - 1], x=P[k, 0])
                                     for k in (1, 2, 3, 10, 11, 12, 13, 30)},
                              vx_all=r(V[1:, 0]), x_all=r(P[1:, 0]),
                              max_step_move=float(np.diff(P[:, 0]).max()))
    print(f"point mass {m:.8g} (pi*1e-4 = {np.pi * 1e-4:.8g}); uncapped terminal speed {1 / (m * 10):.3f}")
    for k in (1, 2, 3, 10, 11, 12, 13, 30):
        print(f"  step {k:>2}: vx {V[k, 0]:.5f}  (v+dt*F/m)*(1-dt*c): {pred[k - 1]:.5f}  "
              f"(v+dt*F/m)/(1+dt*c): {pred_div[k - 1]:.5f}  x {P[k, 0]:.5f}")

    # 6. wall behaviour in hall 0 (L=10) from (5, 0) at rest
    wall_actions = np.array([[0, 1]] * 10 + [[1, 1]] * 10, np.float32)
    w = StarWorld(3, 10)
    WP, WV, _ = rollout(w, wall_actions, start=(5.0, 0.0), carry_velocity=False)
    S["wall"] = dict(start=[5, 0], actions=wall_actions.tolist(), positions=r(WP), velocities=r(WV),
                     max_y=float(WP[:, 1].max()), rest_y=float(WP[10, 1]), rest_vy=float(WV[10, 1]),
                     wall_face_y=0.5)
    print("wall: push (0,1) x10 then (1,1) x10 from (5,0):")
    for k in range(21):
        print(f"  t={k:>2} a={str(wall_actions[k - 1].tolist()) if k else '-':<10} pos ({WP[k, 0]:.6f}, "
              f"{WP[k, 1]:.6f})"
              f"  vel ({WV[k, 0]:.4f}, {WV[k, 1]:.4f})")

    # 7. reference trajectories: 16 episodes, seed 1, L=10, n=3
    acts = np.random.RandomState(1).uniform(-1, 1, (16, 100, 2)).astype(np.float32)
    fresh, carried = [], []
    for carry, out in ((False, fresh), (True, carried)):
        w = StarWorld(3, 10)   # one world for the 16 episodes, as the released env is reused
        for ep in range(16):
            out.append(rollout(w, acts[ep], carry_velocity=carry))
    np.savez_compressed(
        os.path.join(args.out, "trajectories.npz"), actions=acts,
        positions=np.array([x[0] for x in fresh]), velocities=np.array([x[1] for x in fresh]),
        goal=np.array([x[2] for x in fresh], np.int8),
        carried_positions=np.array([x[0] for x in carried]),
        carried_velocities=np.array([x[1] for x in carried]),
        wall_actions=wall_actions, wall_start=np.array([5.0, 0.0]),
        wall_positions=WP, wall_velocities=WV, num_halls=3, hall_length=10.0)
    with open(os.path.join(args.out, "stats.json"), "w") as f:
        json.dump(S, f, indent=1)
    print("wrote", os.path.join(args.out, "stats.json"), "and trajectories.npz")


if __name__ == "__main__":
    main()
