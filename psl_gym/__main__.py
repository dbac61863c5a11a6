"""``python -m psl_gym``: the same as the ``psl-gym`` command."""

import sys

from psl_gym.cli import main

if __name__ == "__main__":
    sys.exit(main())
