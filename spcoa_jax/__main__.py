import sys

from spcoa_jax.cli import main

sys.exit(main())
