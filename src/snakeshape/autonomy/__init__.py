"""autonomy layer."""
