"""Helpers shared by every test package (not fixtures: those live in conftest.py)."""
