"""The ``tetherbar`` command line.

- :mod:`tetherbar.cli.app`: ``main(argv) -> int``, the parser, and the mapping of every
  outcome to its exit code;
- :mod:`tetherbar.cli.exits`: the exit codes, :class:`~tetherbar.cli.exits.UsageError`, and the
  messages that report a user's mistake or a bug;
- :mod:`tetherbar.cli.commands`: one module per subcommand, found at start-up, with the
  arguments they share in :mod:`tetherbar.cli.commands._shared`.
"""

from .app import main
from .exits import EXIT_BUG, EXIT_DOMAIN, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UsageError

__all__ = [
    "main",
    "UsageError",
    "EXIT_OK",
    "EXIT_DOMAIN",
    "EXIT_USAGE",
    "EXIT_BUG",
    "EXIT_INTERRUPTED",
]
