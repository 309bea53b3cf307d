"""The `gyrocopter` command: one module per subcommand."""
