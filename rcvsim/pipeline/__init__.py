"""One scenario run end to end: the world built, the loop run, the run directory written."""
