"""Clients of the service that ship with it (the obstacle feed replayer)."""
