"""The four nodes, one module each, started as `ros2 run tmaze <module>`: thin adapters that turn
messages and parameters into calls of the core packages."""
