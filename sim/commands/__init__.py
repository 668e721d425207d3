"""CLI subcommands. Each module here defines ``register(subparsers)``; :mod:`sim.cli` finds them."""
