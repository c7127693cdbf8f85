"""The ASGI middleware: the browser guard (Host, Origin, token) and the request limits."""
