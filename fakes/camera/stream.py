"""The fake camera as an IP camera: an MJPEG stream over HTTP, as OpenCV's FFmpeg backend reads.

``GET /stream.mjpg`` (or ``/``) answers ``multipart/x-mixed-replace; boundary=frame`` with one
JPEG part per new frame (headers Content-Type, Content-Length, X-Frame-Index, X-Timestamp in
the camera clock's seconds); ``GET /frame.jpg`` answers the newest frame once. Each client gets
the newest frame when it is ready for one, so a slow client skips frames instead of queueing.
Every frame is encoded once, however many clients there are.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import TracebackType
from typing import TypeAlias

import cv2

from fakes.camera.source import FakeCamera, Frame

_logger = logging.getLogger(__name__)

_Request: TypeAlias = socket.socket | tuple[bytes, socket.socket]  # socketserver's request

BOUNDARY = "frame"
DEFAULT_JPEG_QUALITY = 90  # typical of IP cameras; see the tests for the error it adds
SEND_TIMEOUT_S = 5.0  # a client that takes no data for this long is dropped
_POLL_S = 0.1  # how often a waiting client handler looks for close()


class MjpegServer:
    """Serves a FakeCamera's frames on ``http://host:port/stream.mjpg``; port 0 picks a free one."""

    def __init__(
        self,
        camera: FakeCamera,
        host: str = "127.0.0.1",
        port: int = 0,
        jpeg_quality: int = DEFAULT_JPEG_QUALITY,
    ) -> None:
        if not 0 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be in 0..100, not {jpeg_quality}")
        self.camera = camera
        self.jpeg_quality = jpeg_quality
        self._address = (host, port)
        self._httpd: _Httpd | None = None
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._encoded_lock = threading.Lock()
        self._encoded: tuple[int, bytes] = (-1, b"")

    def start(self) -> MjpegServer:
        """Listen and serve (once); returns self."""
        if self._closing.is_set():
            raise RuntimeError("the server was closed")
        if self._httpd is None:
            self._httpd = _Httpd(self._address, _Handler, self)
            self._thread = threading.Thread(
                target=self._httpd.serve_forever,
                kwargs={"poll_interval": _POLL_S},
                name=f"fake camera: http {self.url}",
            )
            self._thread.start()
        return self

    def close(self) -> None:
        """Drop the clients, stop listening and join every thread; safe to call more than once."""
        self._closing.set()
        httpd, self._httpd = self._httpd, None
        if httpd is None:
            return
        httpd.drop_clients()
        httpd.shutdown()
        if self._thread is not None:
            self._thread.join()
        httpd.server_close()  # joins the client handler threads

    def __enter__(self) -> MjpegServer:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def port(self) -> int:
        """The port listened on (after start)."""
        if self._httpd is None:
            raise RuntimeError("the server is not running")
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        """The stream's URL, for cv2.VideoCapture."""
        return f"http://{self._address[0]}:{self.port}/stream.mjpg"

    @property
    def closing(self) -> bool:
        """True once close() was called."""
        return self._closing.is_set()

    def jpeg(self, frame: Frame) -> bytes:
        """The frame's image as JPEG, encoded once per frame."""
        with self._encoded_lock:
            index, data = self._encoded
            if index != frame.index:
                params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
                ok, buffer = cv2.imencode(".jpg", frame.rendering.image_bgr, params)
                if not ok:
                    raise RuntimeError("OpenCV could not encode a frame as JPEG")
                data = buffer.tobytes()
                self._encoded = (frame.index, data)
            return data


def part_header(frame: Frame, length: int) -> bytes:
    """The MIME headers of one JPEG part of the stream, boundary line included."""
    return (
        f"--{BOUNDARY}\r\n"
        "Content-Type: image/jpeg\r\n"
        f"Content-Length: {length}\r\n"
        f"X-Frame-Index: {frame.index}\r\n"
        f"X-Timestamp: {frame.stamp_s:.6f}\r\n"
        "\r\n"
    ).encode("ascii")


class _Httpd(ThreadingHTTPServer):
    """The HTTP server; keeps the open client sockets so close() can drop them."""

    daemon_threads = False  # server_close() joins the handlers: no thread outlives close()
    block_on_close = True

    def __init__(
        self, address: tuple[str, int], handler: type[_Handler], owner: MjpegServer
    ) -> None:
        self.owner = owner
        self._clients: set[socket.socket] = set()
        self._clients_lock = threading.Lock()
        super().__init__(address, handler)

    def process_request(self, request: _Request, client_address: object) -> None:
        if isinstance(request, socket.socket):
            with self._clients_lock:
                self._clients.add(request)
        super().process_request(request, client_address)

    def shutdown_request(self, request: _Request) -> None:
        if isinstance(request, socket.socket):
            with self._clients_lock:
                self._clients.discard(request)
        super().shutdown_request(request)

    def drop_clients(self) -> None:
        """Shut the client sockets down, which ends any blocked send at once."""
        with self._clients_lock:
            clients = list(self._clients)
        for client in clients:
            with contextlib.suppress(OSError):  # already gone
                client.shutdown(socket.SHUT_RDWR)

    def handle_error(self, request: _Request, client_address: object) -> None:
        _logger.warning("fake camera: error serving %s", client_address, exc_info=True)


class _Handler(BaseHTTPRequestHandler):
    server: _Httpd
    timeout = SEND_TIMEOUT_S
    server_version = "dlod-fake-camera/1"

    def do_GET(self) -> None:
        path = self.path.split("?", 1)[0]
        if path in ("/", "/stream.mjpg"):
            self._stream()
        elif path == "/frame.jpg":
            self._one_frame()
        else:
            self.send_error(HTTPStatus.NOT_FOUND, "try /stream.mjpg or /frame.jpg")

    def log_message(self, format: str, *args: object) -> None:
        _logger.debug("fake camera: %s %s", self.address_string(), format % args)

    def _stream(self) -> None:
        owner = self.server.owner
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        self.send_header("Cache-Control", "no-cache, no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        index = -1
        try:
            while not owner.closing:
                frame = owner.camera.wait_frame(index, timeout_s=_POLL_S)
                if frame is None:
                    if owner.camera.closed:
                        return
                    continue
                index = frame.index
                data = owner.jpeg(frame)
                self.wfile.write(part_header(frame, len(data)) + data + b"\r\n")
                self.wfile.flush()
        except OSError:  # the client went away, timed out, or close() dropped it
            _logger.debug("fake camera: client %s left", self.address_string())

    def _one_frame(self) -> None:
        owner = self.server.owner
        frame = owner.camera.wait_frame(timeout_s=SEND_TIMEOUT_S)
        if frame is None:
            self.send_error(HTTPStatus.SERVICE_UNAVAILABLE, "the camera has no frame")
            return
        data = owner.jpeg(frame)
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "image/jpeg")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        try:
            self.wfile.write(data)
        except OSError:
            _logger.debug("fake camera: client %s left", self.address_string())
