"""Reference paths: the Path type and its projection, recordings read and fitted, geodesy, the
speed profile, and generated test tracks. Imports only rcvsim.util (and mpc)."""
