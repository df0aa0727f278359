import sys

from smm_jax.cli import main

sys.exit(main())
