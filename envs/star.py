"""The star maze of the paper's App. D, described once for both the point mass and the Ant.

A central region of radius ``centre_radius`` with ``num_halls`` halls; hall i's axis points at angle
2*pi*i/num_halls. Each hall is ``hall_width`` wide; its side walls start at the "mouth" and run out
along the axis to the end cap that closes it. Between adjacent mouths the central region is closed by
a straight chord wall, so the free space is a convex 2*num_halls-gon (the centre) plus num_halls
rectangles (the halls). Two layouts place the mouth, the cap and the goal:

* ``"released"``: the authors' released StarEnv (``rlkit/envs/star_env.py``): the side walls start
  at distance ``centre_radius`` along the axis; the end cap is ``end_cap / 2`` thick and its inner
  face lies at ``centre_radius + hall_length - end_cap / 2``; goal i is centred *on* that face (only
  the half disc in front of it can be entered).
* ``"inscribed"``: the mouths lie on the central circle (at ``sqrt(centre_radius^2 -
  (hall_width/2)^2)``), the cap's inner face at ``centre_radius + hall_length``, and the goal's disc
  lies inside the hall, touching the cap. The MJX point and the Ant use it.

r_goal(xy) = goal_probs[i] inside goal i's radius, else 0 (uniform by default; a one-hot goal_probs
is the paper's Fig. 2a "one goal hallway").

Building (walls, goals, bounds, drawing) is numpy; the per-step functions (free, signed_distance,
hall_index, goal_index, r_goal) are jnp and take ``xy`` of shape (..., 2).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import jax.numpy as jnp
import numpy as np

import envs as _envs

LAYOUTS = ("released", "inscribed")


@dataclasses.dataclass(frozen=True)
class Star:
    """Geometry of a star maze; see the module docstring.

    ``end_cap`` is the thickness of the wall that closes each hall (half of it in the released layout, as
    there); ``wall_thickness`` that of the side and chord walls (walls lie outside the free space, their inner
    faces are its boundary). ``name`` only prefixes error messages.
    """

    num_halls: int = 3
    hall_length: float = 10.0
    hall_width: float = 1.0
    centre_radius: float = 2.0
    end_cap: float = 1.0
    goal_radius: float = 0.5
    goal_probs: Sequence[float] | None = None
    wall_thickness: float = 0.5
    layout: str = "inscribed"
    name: str = "star"

    def __post_init__(self):
        n, c = self.name, _envs.check
        c(n, "layout", self.layout in LAYOUTS, " or ".join(map(repr, LAYOUTS)))
        c(n, "num_halls", isinstance(self.num_halls, (int, np.integer))
          and not isinstance(self.num_halls, bool)
          and self.num_halls >= 3, "an integer >= 3")
        for f in ("hall_length", "hall_width", "centre_radius", "end_cap", "goal_radius", "wall_thickness"):
            v = getattr(self, f)
            c(n, f, isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
              and math.isfinite(v) and v > 0, "a positive number")
        c(n, "hall_width", self.hall_width / 2 < self.centre_radius * math.sin(math.pi / self.num_halls),
          "< 2*centre_radius*sin(pi/num_halls) = "
          f"{2 * self.centre_radius * math.sin(math.pi / self.num_halls):.3g}"
          " (adjacent halls must not overlap at their mouths)")
        c(n, "goal_radius", 2 * self.goal_radius <= min(self.hall_width, self.hall_length),
          "at most half of min(hall_width, hall_length)")
        if self.goal_probs is not None:
            p = self.goal_probs
            ok = isinstance(p, (tuple, list, np.ndarray)) and len(p) == self.num_halls
            ok = ok and all(isinstance(x, (int, float, np.floating, np.integer)) and x >= 0 for x in p)
            ok = ok and abs(float(sum(p)) - 1.0) < 1e-6
            c(n, "goal_probs", ok, f"None (uniform) or {self.num_halls} non-negative numbers summing to 1")
            object.__setattr__(self, "goal_probs", tuple(float(x) for x in p))
        # Segment arrays for the jnp functions (numpy here; converted to jnp on use).
        object.__setattr__(self, "_seg", self._segments())

    # ---- numpy geometry -------------------------------------------------------------------------
    @property
    def probs(self) -> np.ndarray:
        """goal_probs as an array (uniform when None)."""
        if self.goal_probs is None:
            return np.full(self.num_halls, 1.0 / self.num_halls)
        return np.asarray(self.goal_probs, np.float64)

    @property
    def angles(self) -> np.ndarray:
        return 2 * np.pi * np.arange(self.num_halls) / self.num_halls

    @property
    def axes(self) -> np.ndarray:
        """(num_halls, 2) unit vectors along the hall axes."""
        a = self.angles
        return np.stack([np.cos(a), np.sin(a)], axis=1)

    @property
    def mouth(self) -> float:
        """Distance along a hall's axis where its side walls start."""
        if self.layout == "released":
            return self.centre_radius
        return math.sqrt(self.centre_radius ** 2 - (self.hall_width / 2) ** 2)

    @property
    def cap_thickness(self) -> float:
        return self.end_cap / 2 if self.layout == "released" else self.end_cap

    @property
    def hall_end(self) -> float:
        """Distance along the axis of each hall's end cap (inner face)."""
        if self.layout == "released":
            return self.centre_radius + self.hall_length - self.end_cap / 2
        return self.centre_radius + self.hall_length

    @property
    def goals(self) -> np.ndarray:
        """(num_halls, 2) goal centres."""
        if self.layout == "released":
            return self.axes * self.hall_end
        return self.axes * (self.hall_end - self.goal_radius)

    def _frame(self, i):
        u = self.axes[i]
        return u, np.array([-u[1], u[0]])

    def _segments(self):
        """Wall inner faces: list of (a, b, outward_normal, kind, extend)."""
        h, segs = self.hall_width / 2, []
        for i in range(self.num_halls):
            u, v = self._frame(i)
            un, vn = self._frame((i + 1) % self.num_halls)
            plus, minus = self.mouth * u + h * v, self.mouth * u - h * v
            segs.append((plus, self.hall_end * u + h * v, v, "side", 0.0))
            segs.append((minus, self.hall_end * u - h * v, -v, "side", 0.0))
            segs.append((self.hall_end * u - h * v, self.hall_end * u + h * v, u, "end", self.wall_thickness))
            nxt = self.mouth * un - h * vn
            mid = (plus + nxt) / 2
            segs.append((plus, nxt, mid / np.linalg.norm(mid), "chord", 0.0))
        return segs

    def walls(self) -> list[tuple[np.ndarray, np.ndarray, float]]:
        """Wall boxes as (centre xy, half-sizes (along, across), angle in radians), 4 per hall."""
        out = []
        for a, b, n, kind, ext in self._seg:
            t = self.cap_thickness if kind == "end" else self.wall_thickness
            d = b - a
            length = float(np.linalg.norm(d))
            centre = (a + b) / 2 + n * t / 2
            out.append((centre, np.array([length / 2 + ext, t / 2]), float(math.atan2(d[1], d[0]))))
        return out

    def env_attributes(self, episode_length: int) -> dict:
        """What the trainer reads from an env in this maze (envs/__init__.py's contract): one goal
        per hall, q and d on the agent's xy (observation axes 0 and 1) within the maze's bounds."""
        xmin, xmax, ymin, ymax = self.bounds
        return {"num_goals": self.num_halls, "default_episode_length": episode_length,
                "density_axes": (0, 1), "density_bounds": ((xmin, xmax), (ymin, ymax))}

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the free space."""
        pts = np.concatenate([np.stack([a, b]) for a, b, *_ in self._seg])
        return (float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()),
                float(pts[:, 1].max()))

    # ---- jnp per-step functions -----------------------------------------------------------------
    def signed_distance(self, xy):
        """Distance from xy to the nearest wall face, positive in free space, negative inside walls."""
        xy = jnp.asarray(xy, jnp.float32)
        a = jnp.asarray(np.stack([s[0] for s in self._seg]), jnp.float32)
        b = jnp.asarray(np.stack([s[1] for s in self._seg]), jnp.float32)
        p = xy[..., None, :]
        d = b - a
        t = jnp.clip(jnp.sum((p - a) * d, -1) / jnp.sum(d * d, -1), 0.0, 1.0)
        dist = jnp.min(jnp.linalg.norm(p - (a + t[..., None] * d), axis=-1), axis=-1)
        return jnp.where(self._inside(xy), dist, -dist)

    def _inside(self, xy):
        axes = jnp.asarray(self.axes, jnp.float32)
        along = xy @ axes.T                                         # (..., H)
        across = xy @ jnp.stack([-axes[:, 1], axes[:, 0]], 1).T
        in_hall = (along >= 0) & (along <= self.hall_end) & (jnp.abs(across) <= self.hall_width / 2)
        # Centre polygon: inside every chord's half-plane and within the mouths.
        chords = [(a, n) for a, _, n, kind, _ in self._seg if kind == "chord"]
        cn = jnp.asarray(np.stack([n for _, n in chords]), jnp.float32)
        cc = jnp.asarray(np.array([a @ n for a, n in chords]), jnp.float32)
        in_centre = jnp.all(xy @ cn.T <= cc, -1) & jnp.all(along <= self.mouth, -1)
        return in_centre | jnp.any(in_hall, -1)

    def free(self, xy, margin: float = 0.0):
        """True where xy is in free space at least ``margin`` from every wall (margin < 0 allows that
        much penetration)."""
        return self.signed_distance(xy) >= margin

    def hall_index(self, xy):
        """-1 in the central region (before the mouths), else the hall whose axis is nearest."""
        xy = jnp.asarray(xy, jnp.float32)
        along = xy @ jnp.asarray(self.axes, jnp.float32).T
        i = jnp.argmax(along, -1)
        return jnp.where(jnp.max(along, -1) > self.mouth, i, -1).astype(jnp.int32)

    def goal_index(self, xy):
        """-1, or the goal whose radius contains xy."""
        xy = jnp.asarray(xy, jnp.float32)
        d = jnp.linalg.norm(xy[..., None, :] - jnp.asarray(self.goals, jnp.float32), axis=-1)
        i = jnp.argmin(d, -1)
        return jnp.where(jnp.min(d, -1) <= self.goal_radius, i, -1).astype(jnp.int32)

    def r_goal(self, xy):
        """goal_probs[i] inside goal i, else 0."""
        g = self.goal_index(xy)
        p = jnp.asarray(self.probs, jnp.float32)
        return jnp.where(g >= 0, p[jnp.maximum(g, 0)], 0.0)

    # ---- drawing --------------------------------------------------------------------------------
    def draw(self, ax, start=(0.0, 0.0), goal_labels: bool = True, wall_color="0.25", goal_color="tab:green"):
        """Draws walls (to scale), goals (shaded by goal_probs) and the start on a matplotlib Axes."""
        from matplotlib import patches, transforms

        for centre, half, ang in self.walls():
            r = patches.Rectangle((-half[0], -half[1]), 2 * half[0], 2 * half[1], color=wall_color, lw=0)
            r.set_transform(transforms.Affine2D().rotate(ang).translate(*centre) + ax.transData)
            ax.add_patch(r)
        p = self.probs
        for i, g in enumerate(self.goals):
            alpha = 0.15 + 0.6 * p[i] / max(p.max(), 1e-12)
            ax.add_patch(patches.Circle(g, self.goal_radius, color=goal_color, alpha=alpha, lw=0))
            if goal_labels:
                ax.annotate(f"{i}", g, ha="center", va="center", fontsize=8)
        if start is not None:
            ax.plot(*start, marker="*", color="tab:red", ms=10, ls="")
        xmin, xmax, ymin, ymax = self.bounds
        pad = max(self.wall_thickness, self.end_cap) + 0.2
        ax.set_xlim(xmin - pad, xmax + pad)
        ax.set_ylim(ymin - pad, ymax + pad)
        ax.set_aspect("equal")
        return ax

    def render(self, path, title: str | None = None, dpi: int = 120) -> str:
        """Writes a top-down PNG of the maze to ``path``; returns the path."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 5))
        self.draw(ax)
        ax.set_title(title or f"star: {self.num_halls} halls, length {self.hall_length:g}")
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
        plt.close(fig)
        return str(path)


def render(name: str, path, **kwargs) -> str:
    """Top-down PNG of registered star env ``name`` (built with ``kwargs``): walls, goals, start."""
    env = _envs.make(name, **kwargs)
    star = getattr(env, "star", None)
    _envs.check(name, "render", star is not None, "a star env (this env has no maze to draw)")
    return star.render(path, title=f"{name}: {star.num_halls} halls, length {star.hall_length:g}")
