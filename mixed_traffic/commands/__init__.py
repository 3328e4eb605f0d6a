"""The CLI's command groups: each module has ``register(subparsers)``; cli.py lists them."""
