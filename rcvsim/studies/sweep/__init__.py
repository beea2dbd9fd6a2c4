"""Sweeps: the spec and its axes, the engines (local pool, Ray), the worker, the table and report."""
