"""observers layer."""
