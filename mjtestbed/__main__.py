"""``python -m mjtestbed``: the same as the ``mjtestbed`` command."""

from mjtestbed.cli import main

main()
