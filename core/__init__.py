"""Shared core of grainlab: version and settings (read once, used by the API and the workers)."""

__version__ = "0.1.0"
