"""The viser server answers the workstation's proxy only.

viser listens on a loopback TCP port, which every local process can reach, and sends
its whole scene to any websocket that offers its subprotocol. :func:`guard_viser`
makes it refuse a connection that does not carry a secret drawn at each start in the
:data:`SECRET_HEADER` header: such a connection is closed (1008) before it is sent
anything. The workstation's ``/viewer`` proxy sends the secret
(:attr:`SceneViewer.proxy_headers`); browsers never see it.

viser offers no hook on its handshake, so the check is one of its own client-connect
callbacks, which run before it starts sending to the client; it reads the handshake
headers from viser's table of live connections.
"""

from __future__ import annotations

import hmac
import logging
import secrets

import viser
from viser.infra import WebsockClientConnection

log = logging.getLogger(__name__)

SECRET_HEADER = "X-Stripescan-Viewer"
CLOSE_POLICY = 1008


def guard_viser(server: viser.ViserServer) -> dict[str, str]:
    """Make ``server`` serve only websockets that carry a new secret; the headers to send.

    Clients that connected before the guard (in the moment since the server started,
    before any scene was set up) are disconnected.
    """
    secret = secrets.token_urlsafe(32).encode()
    infra = server._websock_server  # viser's websocket server (no public accessor)

    async def check(client: WebsockClientConnection) -> None:
        connection = infra._live_connections.get(client.client_id)
        if connection is None:
            return
        request = connection.request
        given = request.headers.get(SECRET_HEADER, "") if request is not None else ""
        if not hmac.compare_digest(given.encode(), secret):
            log.warning("3D viewer: refused a direct connection to the viser port")
            await connection.close(CLOSE_POLICY, "connect through the workstation's /viewer")

    infra.on_client_connect(check)
    infra.disconnect_all_clients()
    return {SECRET_HEADER: secret.decode()}
