"""IoI core (temporary init)."""
