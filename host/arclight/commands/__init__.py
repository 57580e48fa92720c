"""Subcommands of the `arclight` command, one module each (see arclight.cli.COMMANDS)."""
