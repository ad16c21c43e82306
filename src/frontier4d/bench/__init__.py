"""Benchmarks behind ``frontier4d bench {sim,state,net} --json`` (never part of the default tests)."""
