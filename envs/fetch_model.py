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
import importlib.metadata
import importlib.util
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
# to compile and to run than the older emitters. So they are off for this env where jax runs on the
# CPU: through XLA_FLAGS when the env is built before jax starts its backends (then a plain jax.jit,
# as brax code writes it, gets it too: ``cpu_flag_for_plain_jit``), and for the trainer's programs
# through EnvSpec's compiler_options where XLA has a per-program option (``cpu_compiler_options``).
# XLA's switch changed after jaxlib 0.11.0: up to it, the flag xla_cpu_use_fusion_emitters (also a
# compile option); later XLAs dropped that flag (an unknown flag in XLA_FLAGS aborts the process, an
# unknown compile option fails the compile) and take the backend extra option
# xla_cpu_disable_new_fusion_emitters, which has no compile-option form (XLA takes no map-valued
# option per program). Both are CPU-only: where jax will run on a GPU or TPU the env sets neither.
LAST_JAXLIB_WITH_FLAG = (0, 11, 0)
COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
CPU_EXTRA_OPTION = "xla_cpu_disable_new_fusion_emitters=true"
CPU_FLAG_NEW = f"--xla_backend_extra_options={CPU_EXTRA_OPTION}"


def xla_has_flag() -> bool:
    """Whether the installed jaxlib's XLA knows ``CPU_FLAG`` (by jaxlib's version; starts no backend)."""
    from jax._src.lib import version
    return tuple(version[:3]) <= LAST_JAXLIB_WITH_FLAG


def runs_on_cpu() -> bool:
    """Whether jax's default backend will be the CPU, told without starting the backends: JAX_PLATFORMS
    (jax_platforms) names cpu first, or names none and no accelerator plugin is installed (a module or
    entry point under jax_plugins, as jax's CUDA and ROCm plugins install, or libtpu)."""
    platforms = jax.config.jax_platforms
    if platforms:
        return platforms.split(",")[0].strip() == "cpu"
    return not (importlib.util.find_spec("jax_plugins") or importlib.util.find_spec("libtpu")
                or importlib.metadata.entry_points(group="jax_plugins"))


def cpu_switch() -> tuple[str, str]:
    """(the setting as name=value, the XLA_FLAGS flag that holds it) that turns the fusion emitters
    off in the installed XLA: ``CPU_FLAG`` up to jaxlib 0.11.0, ``CPU_FLAG_NEW`` after."""
    return (CPU_FLAG[2:], CPU_FLAG) if xla_has_flag() else (CPU_EXTRA_OPTION, CPU_FLAG_NEW)


def cpu_compiler_options() -> dict | None:
    """The env's per-program options (after the backends started): ``COMPILER_OPTIONS`` on the CPU
    where XLA has them, else None."""
    return dict(COMPILER_OPTIONS) if jax.default_backend() == "cpu" and xla_has_flag() else None


def cpu_flag_for_plain_jit() -> bool:
    """Adds the installed XLA's flag (``CPU_FLAG``, or ``CPU_FLAG_NEW`` where XLA has no CPU_FLAG) to
    XLA_FLAGS while jax's backends have not started and will run on the CPU (a flag the user set stays
    theirs); after they started, XLA has read its flags: a one-line warning says what to do.
    True when a plain ``jax.jit`` of this env compiles with the fusion emitters off."""
    from jax._src import xla_bridge
    setting, flag = cpu_switch()
    name = setting.split("=")[0]
    flags = os.environ.get("XLA_FLAGS", "")
    if name in flags:
        return setting in flags
    if not xla_bridge.backends_are_initialized():
        if not runs_on_cpu():
            return False
        os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()
        return True
    if jax.default_backend() == "cpu":
        how = ("the smm-jax trainer sets it per program itself" if xla_has_flag() else
               "this XLA has no per-program form of it: the trainer's programs need it too")
        warnings.warn(f"{NAME}: jax started before this env was built, so a plain jax.jit of its step "
                      f"compiles slowly on the CPU; build the env first or set XLA_FLAGS={flag} "
                      f"({how})", stacklevel=3)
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
               max_contact_points: int | None = 4, timestep: float | None = None) -> mujoco.MjSpec:
    """gym's pick-and-place model, MJX-ready (see the module docstring for the edits); ``timestep``
    (s) replaces the model's 0.002 when given."""
    spec = mujoco.MjSpec.from_file(model_path())
    if timestep is not None:
        spec.option.timestep = timestep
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
