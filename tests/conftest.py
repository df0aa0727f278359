import os

# Tests run on the CPU (also on a machine with a GPU), where same-seed runs are bitwise reproducible.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# Most of the suite's time is XLA compiling CPU programs that then run for seconds. LLVM at -O1 and
# XLA's older loop emitters compile them about 2x faster (measured: a point_star trainer 22 s -> 9 s
# of compile CPU, its 8k-step run 2.3 s -> 2.5 s; the whole suite ~1050 s -> ~660 s of CPU). Same
# programs, same assertions; rounding differs from XLA's default flags, which over a training run
# changes a seed's numbers a little (the measured values quoted in the tests are for these flags).
# Set in the environment, so subprocesses (experiment smoke runs, the sharded-devices script) get
# them too. An XLA_FLAGS that already names a flag keeps its value: to test with XLA's defaults, run
# XLA_FLAGS="--xla_backend_optimization_level=3 --xla_cpu_use_fusion_emitters=true" pytest. A jaxlib
# without one of these flags aborts at start-up ("Unknown flag in XLA_FLAGS: ..."): drop it here.
FAST_COMPILE_XLA_FLAGS = ("--xla_backend_optimization_level=1", "--xla_cpu_use_fusion_emitters=false")
_flags = os.environ.get("XLA_FLAGS", "")
for _f in FAST_COMPILE_XLA_FLAGS:
    if _f.split("=")[0] not in _flags:
        _flags = f"{_flags} {_f}".strip()
os.environ["XLA_FLAGS"] = _flags


# Test files by their measured cost, heaviest first (serial seconds on 2 idle cores with the flags
# above; the experiments file runs two smoke subprocesses at a time). pytest-xdist's loadfile gives
# whole files to its two workers in this order (pyproject: --no-loadscope-reorder; its default order
# is by number of tests, which queued the heaviest files last): longest first, so the small files
# fill the gaps at the end instead of a heavy one starting last. A file not listed here runs first.
HEAVIEST_FIRST = ("test_experiments.py",          # ~140 s wall, ~250 s CPU (5 smoke experiments)
                  "test_fetch.py",                # ~95 s (Fig. 2c smoke: one MJX program, ~80 s)
                  "test_envs.py",                 # ~80 s (brax's SAC ~30 s)
                  "test_point_star_learning.py",  # ~70 s
                  "test_train.py",                # ~50 s
                  "test_cli.py",                  # ~30 s
                  "test_baselines.py",            # ~20 s
                  "test_parallel.py",             # ~15 s
                  "test_units.py",                # ~8 s
                  "test_checkpoint.py")           # ~5 s


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVIEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, -1))   # stable: a file's own order is kept
