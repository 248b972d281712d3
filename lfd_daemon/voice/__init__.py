"""Voice keyword spotting."""
