"""The package version: one place, at the ground of the house (every room may import it)."""

__version__ = "0.1.0"
