"""orbit layer."""
