"""A TCP link between a client and the simulated Spot that a test can cut, as a radio link drops.

:class:`TcpLink` listens on a free loopback port and forwards each connection to the server byte
for byte (TLS passes through untouched). :meth:`TcpLink.cut` drops every connection with a reset
and refuses new ones (the client sees the robot vanish); :meth:`TcpLink.blackhole` keeps the
connections open but lets nothing through (the client's calls time out).
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading


class TcpLink:
    """Forward ``127.0.0.1:port`` to ``target_host:target_port``.

    Args:
        target_host: The server's address.
        target_port: The server's port.
        listen_host: Where the link listens.
    """

    def __init__(self, target_host: str, target_port: int, listen_host: str = "127.0.0.1") -> None:
        self.target = (target_host, target_port)
        self._listener = socket.create_server((listen_host, 0))
        self.host = listen_host
        self.port = self._listener.getsockname()[1]
        self._sockets: list[socket.socket] = []
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._blackholed = threading.Event()
        self._thread = threading.Thread(target=self._accept, name="tcp-link", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            try:
                upstream = socket.create_connection(self.target, timeout=5.0)
                upstream.settimeout(None)
            except OSError:
                client.close()
                continue
            with self._lock:
                if self._closed.is_set():
                    client.close()
                    upstream.close()
                    return
                self._sockets += [client, upstream]
            for src, dst in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(src, dst), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                if not self._blackholed.is_set():
                    dst.sendall(data)
        except OSError:
            pass
        finally:
            with contextlib.suppress(OSError):
                dst.shutdown(socket.SHUT_WR)

    def blackhole(self) -> None:
        """Let nothing through from now on (connections stay open)."""
        self._blackholed.set()

    def cut(self) -> None:
        """Drop every connection with a reset and stop accepting new ones."""
        self._closed.set()
        with contextlib.suppress(OSError):
            self._listener.close()
        with self._lock:
            sockets, self._sockets = self._sockets, []
        for s in sockets:
            with contextlib.suppress(OSError):
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)  # wakes the pump threads blocked in recv
            with contextlib.suppress(OSError):
                s.close()

    def close(self) -> None:
        """Same as :meth:`cut`."""
        self.cut()

    def __enter__(self) -> TcpLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
