"""``python -m flapfsi.cli``: the same as the ``flapfsi`` command."""
import sys

from flapfsi.cli import main

sys.exit(main())
