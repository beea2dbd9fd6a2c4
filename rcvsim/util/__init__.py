"""The ground floor: number checks, input fields and their error, files, signals, progress, provenance.

Imports nothing of rcvsim above it (tests/test_layers.py).
"""
