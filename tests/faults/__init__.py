"""Fault suite (a package, so its conftest does not shadow tests/conftest.py as the module 'conftest')."""
