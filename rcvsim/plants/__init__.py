"""Plants: the simulated vehicles a controller drives."""
