"""rcvsim: a testbed for MPC path following with the KTH Research Concept Vehicle."""

__version__ = "0.1.0"
