"""grr-slam Gymnasium environment, worlds, simulation, comparison harness and CLI."""
