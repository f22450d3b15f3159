"""reatool: structures with mass dampers driven by regenerative electric actuators."""

__version__ = "0.1.0"
