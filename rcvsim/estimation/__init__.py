"""State estimation between the sensors and the controllers (issue 15; docs/estimation.md)."""
