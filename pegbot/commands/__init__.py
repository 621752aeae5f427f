"""The `pegbot` subcommands, one module per command group."""
