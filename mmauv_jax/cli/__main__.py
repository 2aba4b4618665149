"""`python -m mmauv_jax.cli`: the same as the `mmauv` command."""
import sys

from mmauv_jax.cli.main import main

sys.exit(main())
