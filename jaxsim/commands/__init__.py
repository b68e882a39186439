"""Subcommands of `derot` (see jaxsim.cli)."""
