"""``python -m toolbox.cli``: the ``toolbox`` command."""
import sys

from toolbox.cli import console

sys.exit(console())
