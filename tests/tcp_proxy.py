"""A loopback TCP forwarder that can make a server disappear: ``down()`` drops every open
connection and refuses new ones; ``cut_after(n)`` does so once n bytes went client -> server
(mid-upload). ``up()`` serves again; the server behind keeps its state."""

from __future__ import annotations

import contextlib
import socket
import threading


class Proxy:
    def __init__(self, target_port: int) -> None:
        self.target = ("127.0.0.1", target_port)
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = int(self.sock.getsockname()[1])
        self.is_up = True
        self.sent = 0
        self.cut_at: int | None = None
        self._lock = threading.Lock()
        self._conns: list[socket.socket] = []
        self._stop = False
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self._stop:
            try:
                client, _ = self.sock.accept()
            except OSError:
                return
            if not self.is_up:
                client.close()
                continue
            try:
                upstream = socket.create_connection(self.target)
            except OSError:
                client.close()
                continue
            with self._lock:
                self._conns += [client, upstream]
            threading.Thread(target=self._pipe, args=(client, upstream, True),
                             daemon=True).start()
            threading.Thread(target=self._pipe, args=(upstream, client, False),
                             daemon=True).start()

    def _pipe(self, src: socket.socket, dst: socket.socket, upward: bool) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data or not self.is_up:
                    break
                if upward:
                    with self._lock:
                        self.sent += len(data)
                        over = self.cut_at is not None and self.sent >= self.cut_at
                    if over:
                        self.down()
                        break
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                with contextlib.suppress(OSError):
                    s.close()

    def cut_after(self, n_bytes: int) -> None:
        with self._lock:
            self.sent, self.cut_at = 0, n_bytes

    def down(self) -> None:
        self.is_up = False
        with self._lock:
            conns, self._conns = self._conns, []
        for c in conns:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                c.close()

    def up(self) -> None:
        with self._lock:
            self.cut_at = None
        self.is_up = True

    def close(self) -> None:
        self._stop = True
        self.down()
        with contextlib.suppress(OSError):
            self.sock.close()
