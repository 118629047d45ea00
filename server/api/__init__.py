"""The HTTP and WebSocket surface: routes, request/response schemas, middleware, the WebSocket protocol."""
