import os

# Tests run on the CPU, single-threaded per op, so numbers are reproducible.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
