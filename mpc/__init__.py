"""LTV model predictive controllers for path following (no MuJoCo, no rcvsim imports)."""
