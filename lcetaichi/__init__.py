"""lcetaichi: light-driven snap-through of pre-strained LCE strips."""

__version__ = "0.1.0"
