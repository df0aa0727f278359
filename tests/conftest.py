import os

# Tests run on the CPU (also on a machine with a GPU), where same-seed runs are bitwise reproducible.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
