"""continuation layer."""
