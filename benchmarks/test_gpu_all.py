"""gpu_all.sh runs its benchmarks one after another, unattended, so a line that fails wastes its
share of the run: every command it holds must name a kept benchmark and pass it only arguments
that benchmark's parser accepts."""
from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent / "gpu_all.sh"
RUN = re.compile(r"^run (\d+) (\w+) (.*)$")


def commands():
    """(limit, benchmark, argv) of every ``run LIMIT NAME ARGS...`` line of gpu_all.sh."""
    out = []
    for line in SCRIPT.read_text().splitlines():
        m = RUN.match(line.strip())
        if m:
            out.append((int(m[1]), m[2], shlex.split(m[3])))
    return out


def test_gpu_all_has_commands_that_fit_one_call():
    cmds = commands()
    assert {name for _, name, _ in cmds} >= {"million_steps", "seed_scaling", "overhead", "vs_brax_sac",
                                             "env_throughput", "compile_time", "memory"}
    assert all(limit <= 600 for limit, _, _ in cmds)     # the device's limit per command


@pytest.mark.parametrize("limit,name,argv", commands(), ids=lambda x: x if isinstance(x, str) else None)
def test_gpu_all_arguments_parse(limit, name, argv):
    module = importlib.import_module(f"benchmarks.{name}")
    parser = module.parser()
    parser.exit = lambda status=0, message=None: pytest.fail(f"{name} {shlex.join(argv)}: {message}")
    parser.parse_args(argv)
