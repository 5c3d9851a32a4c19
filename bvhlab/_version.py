"""The one source of the version: setuptools reads it (dynamic version), bvhlab re-exports it."""

__version__ = "0.1.0"
