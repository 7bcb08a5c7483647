"""Serving beyond loopback: the token gate for the console and the live view."""
