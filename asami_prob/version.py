"""The library's version, in a module of its own: any module may read it without importing the package's names."""

__version__ = "0.1.0"
