"""Command-line entry points (``python -m gpocc_env.cli.<name>``)."""
