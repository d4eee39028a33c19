"""The population store of a run (SQLite) and its run-directory artifacts."""
