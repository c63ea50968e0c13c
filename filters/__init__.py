"""grr-slam filters: FastSLAM 1.0/2.0 with pluggable resamplers (RSR, GRR, classic schemes)."""
