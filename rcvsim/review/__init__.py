"""Off-screen review of runs: thesis-style figures, Rerun recordings, headless MuJoCo video.

Each submodule is imported only when its output is asked for, so a plain run pays nothing.
"""
