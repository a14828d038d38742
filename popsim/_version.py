"""popsim's version, in a module of its own so that no module imports the package face."""

__version__ = "0.2.0"
