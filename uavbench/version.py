"""The suite's version (pyproject.toml's ``version``), in a module of its own so that
the store and the parser read it without importing the package facade."""

__version__ = "0.1.0"
