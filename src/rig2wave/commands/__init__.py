"""Subcommands of the ``rig2wave`` CLI (see rig2wave.cli.COMMANDS)."""
