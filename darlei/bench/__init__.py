"""Benchmarks shared by the `darlei bench` commands and the scripts under benchmarks/."""
