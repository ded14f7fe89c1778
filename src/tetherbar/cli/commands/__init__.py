"""Subcommands of the ``tetherbar`` command line, one module each (see ``cli.COMMAND_MODULES``)."""
