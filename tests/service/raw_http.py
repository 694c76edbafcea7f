"""HTTP/1.1 over a raw socket, for tests that must control what a client sends and when."""

from __future__ import annotations

import re
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import uvicorn

START_TIMEOUT_S = 30


async def no_app(scope, receive, send):
    """An ASGI app for a protocol that serves nothing."""


def read_head(sock: socket.socket) -> tuple[str, dict[str, str], bytes]:
    """An answer's status line and headers, and what has arrived of its body."""
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        assert chunk, f"connection closed after {data!r}"
        data += chunk
    head, rest = data.split(b"\r\n\r\n", 1)
    status, *lines = head.decode("latin-1").split("\r\n")
    return status, {k.lower(): v.strip() for k, v in (line.split(":", 1) for line in lines)}, rest


def read_answer(sock: socket.socket) -> tuple[str, dict[str, str], bytes]:
    """One answer framed by its Content-Length: status line, headers, body."""
    status, headers, body = read_head(sock)
    while len(body) < int(headers.get("content-length", 0)):
        chunk = sock.recv(65536)
        assert chunk, "connection closed inside the body"
        body += chunk
    return status, headers, body


def read_until_closed(sock: socket.socket) -> bytes:
    """All the server sends until it closes the connection."""
    data = b""
    while chunk := sock.recv(65536):
        data += chunk
    return data


def answers_in(data: bytes) -> list[tuple[int, bytes]]:
    """The status and body of each answer in ``data``: answers framed by their Content-Length, one
    after another (to pipelined requests)."""
    answers = []
    while data:
        head, data = data.split(b"\r\n\r\n", 1)
        length = int(re.search(rb"(?im)^content-length: *(\d+)", head)[1])
        answers.append((int(head.split()[1]), data[:length]))
        data = data[length:]
    return answers


@contextmanager
def refusing_port() -> Iterator[int]:
    """A port of 127.0.0.1 that refuses every connection while the block runs: bound here and never
    listened on, so that no other program can listen on it meanwhile (a port found free can be taken)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        yield sock.getsockname()[1]


@contextmanager
def uvicorn_in_a_thread(app, **config) -> Iterator[int]:
    """``app`` served by uvicorn over real HTTP inside this process, so that the test can break it or hold
    it (``config``: more of ``uvicorn.Config``'s arguments); its port.

    The socket is bound here and handed to uvicorn: a port found free and bound later can be taken meanwhile."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_config=None, **config))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [listener]})
    thread.start()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not server.started:
            assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
            time.sleep(0.02)
        yield listener.getsockname()[1]
    finally:
        server.should_exit = True
        thread.join(START_TIMEOUT_S)
        listener.close()
