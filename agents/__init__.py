"""grr-slam agents: scripted and learned exploration policies."""
