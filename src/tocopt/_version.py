"""The package version (a leaf module, so that any tocopt module can read it)."""

__version__ = "0.1.0"
