"""Scenario files shipped with kneecosim (package data, found through importlib.resources)."""
