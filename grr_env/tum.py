"""Compatibility name: TUM trajectory files live in :mod:`grr_env.replay.tum`."""

from grr_env.replay.tum import read_tum, trace_timestamps, write_tum

__all__ = ["read_tum", "trace_timestamps", "write_tum"]
