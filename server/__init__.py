"""The hybrid-planner service: HTTP/WebSocket API (FastAPI) and the 3D viewer (viser).

``server`` imports the planner only through ``planner/__init__.py``. Entry points:
:func:`server.main.create_app` (the ASGI app) and :func:`server.serve.serve` (``hybrid-planner serve``).
"""
