"""Clients of the service that ship with it: the typed Python client (``client``, answers typed in ``wire``) and the obstacle feed replayer (``feed``)."""
