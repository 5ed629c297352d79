"""The `tmaze` command line: one module per subcommand, which parses and checks its arguments and
calls the layers below (docs/design.md §11)."""
