"""gym's Fetch pick-and-place model, ready for MJX.

Model: ``fetch/pick_and_place.xml`` and its meshes from the ``gymnasium-robotics`` package (the optional
extra ``pip install -e '.[fetch]'``), loaded with ``mujoco.MjSpec`` and edited by ``fetch_spec`` so MJX
takes it and runs it fast; the arm keeps its real kinematics and inertias (every body has an explicit
``<inertial>``, so no geom changes a mass):
  * collisions only between the two fingers, the block, the table and the floor, chosen by
    contype/conaffinity bits (fingers-block, fingers-table, block-table, block-floor); every link mesh
    (arm, torso, head, base, gripper palm) is visual only (contype = conaffinity = 0). MJX rejects the
    model as it ships: it has no plane-mesh collision with a margin, and mesh-mesh collisions would be
    slow anyway. The geoms keep their own friction / condim / solref / solimp, so the contacts that
    remain are the model's;
  * the solver's ``iterations`` / ``ls_iterations`` (the model: Newton 100 / 50) are options, 10 / 10 by
    default, and its ``tolerance`` (the model's 1e-8) an option too (under ``vmap`` the solver runs until
    every env has converged or the cap is reached); ``max_contact_points`` (MJX's numeric of that
    name; MuJoCo C ignores it) keeps the 4 deepest contacts of each contact kind by default (the
    fingers' and the block's), null every contact the pairs make. Both defaults are measured against
    MuJoCo C with the model's own solver (``benchmarks/fetch_solver.py``, docs/protocol.md). Known issue:
    under ``vmap`` the resting block creeps by millimetres on the table over an episode (float32;
    unbatched it holds, as in MuJoCo C),
    and the gripper sags by millimetres in MJX (not in C); cause open, numbers in docs/protocol.md
    (Fetch section);
  * nothing else: the mocap weld, the fingers' position servos (kp 30000, ctrlrange 0..0.2), the
    timestep 0.002 s and Euler integration are the model's.
"""
from __future__ import annotations

import contextlib
import io
import os
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs as _envs

NAME = "fetch"
EXTRA = "pip install -e '.[fetch]'"
FINGER_GEOMS = ("robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link")
# collision bits: fingers hit block and table; block hits table and floor (nothing else collides)
_BITS = {"finger": (2, 0), "object0": (1, 2), "table0": (0, 3), "floor0": (0, 1)}

# XLA's CPU fusion emitters turn MJX's forward kinematics of this arm (a chain of a dozen bodies)
# under vmap into loop fusions that recompute the chain for every output element, many times slower
# to compile and to run than the older emitters. So they are off for this env: through XLA_FLAGS when
# the env is built before jax starts its backends (then a plain jax.jit, as brax code writes it, gets
# it too: ``cpu_flag_for_plain_jit``), and always for the trainer's programs (EnvSpec's
# compiler_options). The option exists only in XLA's CPU compiler: on other backends the env sets none.
COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"


def cpu_flag_for_plain_jit() -> bool:
    """Adds ``CPU_FLAG`` to XLA_FLAGS while jax's backends have not started (a flag the user set
    stays theirs); after they started, XLA has read its flags: a one-line warning says what to do.
    True when a plain ``jax.jit`` of this env compiles with the fusion emitters off."""
    from jax._src import xla_bridge
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags:
        return "xla_cpu_use_fusion_emitters=false" in flags
    if not xla_bridge.backends_are_initialized():
        os.environ["XLA_FLAGS"] = f"{flags} {CPU_FLAG}".strip()
        return True
    if jax.default_backend() == "cpu":
        warnings.warn(f"{NAME}: jax started before this env was built, so a plain jax.jit of its step "
                      f"compiles slowly on the CPU; build the env first or set XLA_FLAGS={CPU_FLAG} "
                      "(the smm-jax trainer sets it per program itself)", stacklevel=3)
    return False


def model_path() -> str:
    """Path of gymnasium-robotics' fetch/pick_and_place.xml; EnvError naming the extra if it is missing."""
    try:   # its import prints a notice on the Adroit envs; only its files are used
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import gymnasium_robotics
    except ImportError:
        raise _envs.EnvError(f"{NAME}: needs the gymnasium-robotics package: {EXTRA}") from None
    path = os.path.join(os.path.dirname(gymnasium_robotics.__file__), "envs", "assets", "fetch",
                        "pick_and_place.xml")
    if not os.path.exists(path):
        raise _envs.EnvError(f"{NAME}: {path} not found in gymnasium-robotics; reinstall it: {EXTRA}")
    return path


def fetch_spec(iterations: int = 10, ls_iterations: int = 10, tolerance: float = 1e-8,
               max_contact_points: int | None = 4) -> mujoco.MjSpec:
    """gym's pick-and-place model, MJX-ready (see the module docstring for the edits)."""
    spec = mujoco.MjSpec.from_file(model_path())
    for g in spec.geoms:
        if g.parent.name == "table0":
            g.name = "table0"              # the table's geom is unnamed in the XML
        key = "finger" if g.name in FINGER_GEOMS else g.name
        g.contype, g.conaffinity = _BITS.get(key, (0, 0))
    spec.option.iterations = iterations
    spec.option.ls_iterations = ls_iterations
    spec.option.tolerance = tolerance
    if max_contact_points is not None:   # MJX keeps the deepest this many per contact kind (condim)
        spec.add_numeric(name="max_contact_points", data=[max_contact_points])
    return spec


def mat2euler(mat):
    """gym's ``rotations.mat2euler`` for one 3x3 matrix."""
    cy = jnp.sqrt(mat[2, 2] ** 2 + mat[1, 2] ** 2)
    cond = cy > np.finfo(np.float64).eps * 4.0
    ez = jnp.where(cond, -jnp.arctan2(mat[0, 1], mat[0, 0]), -jnp.arctan2(-mat[1, 0], mat[1, 1]))
    ey = -jnp.arctan2(-mat[0, 2], cy)
    ex = jnp.where(cond, -jnp.arctan2(mat[1, 2], mat[2, 2]), 0.0)
    return jnp.stack([ex, ey, ez])
