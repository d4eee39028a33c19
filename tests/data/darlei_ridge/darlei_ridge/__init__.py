"""A darlei plugin package for the tests (tests/test_plugins.py)."""
