"""Duet backend: records, dashboards, exports and the built front end."""

__version__ = "0.1.0"
