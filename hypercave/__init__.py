"""hypercave: walk around inside four-dimensional data."""

__version__ = "0.1.0"
