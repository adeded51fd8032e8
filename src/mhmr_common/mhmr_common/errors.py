"""The one error type users see: a problem with their input, in one line.

Its own module so that every layer (config loading, the plugin registry) can
raise it without importing the others; ``mhmr_common.config`` re-exports it.
"""
from __future__ import annotations


class ConfigError(ValueError):
    """A configuration problem, phrased for the user in one line."""
