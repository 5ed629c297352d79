"""The `tmaze` command line and the environment defaults every entry point applies."""
