"""``python -m flapfsi.cli``: the same as the ``flapfsi`` command."""
from flapfsi.cli import console

console()
