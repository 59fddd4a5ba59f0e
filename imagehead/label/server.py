"""The labelling tool's local web server (``imagehead label DIR``).

Bound to 127.0.0.1 only. It serves one page and the images of one viseme set
and takes the page's saves. Only files the manifest names, inside DIR, are
ever read (no path traversal, no symlink escape); requests whose Host or
Origin is not this server are refused (DNS rebinding, other sites); every
write carries a per-session token that only the page knows.

Saves are atomic (temporary file and rename) and keep the previous manifest
as ``visemes.json.bak``: a crash or a killed server never leaves a broken
manifest.
"""

import hmac
import http.server
import io
import json
import os
import secrets
import shutil
import threading
from importlib import resources
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

import numpy as np

from .._io import write_text_atomic
from ..errors import InputError
from .checks import check_manifest

__all__ = ["LabelServer", "serve"]

_MAX_BODY = 8 * 1024 * 1024
_BROWSER_SUFFIXES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


class LabelServer(http.server.ThreadingHTTPServer):
    """A labelling server for the viseme set in `root`.

    Parameters
    ----------
    root : pathlib.Path
        The set's directory (holding ``visemes.json``).
    port : int
        0 picks a free port.
    """

    daemon_threads = True
    allow_reuse_address = False

    def __init__(self, root, port=8765):
        self.root = Path(root).resolve()
        self.manifest_path = self.root / "visemes.json"
        self.token = secrets.token_urlsafe(24)
        self.lock = threading.Lock()
        try:
            super().__init__(("127.0.0.1", port), _Handler)
        except OSError as exc:
            raise InputError(f"cannot listen on 127.0.0.1:{port} ({exc.strerror}); "
                             f"try another port with --port, e.g. --port {port + 1}") from None

    @property
    def port(self):
        """int: the port the server listens on."""
        return self.server_address[1]

    @property
    def url(self):
        """str: the page's address."""
        return f"http://127.0.0.1:{self.port}/"

    def manifest(self):
        """Return the manifest as JSON data (read fresh from disk)."""
        return json.loads(self.manifest_path.read_text(encoding="utf-8"))

    def resolve_image(self, name):
        """Return the path of an image the manifest names, or None if the name is not one of them.

        The name must be listed in the manifest and resolve (symlinks
        followed) to a file inside the set's directory.
        """
        names = {entry.get("image") for entry in self.manifest().get("visemes", [])}
        if name not in names or not isinstance(name, str):
            return None
        path = (self.root / name).resolve()
        if not path.is_relative_to(self.root) or not path.is_file():
            return None
        return path

    def save(self, data):
        """Write a manifest atomically, keeping the previous one as ``visemes.json.bak``."""
        if not isinstance(data, dict) or not isinstance(data.get("visemes"), list):
            raise InputError("a manifest must be an object with a 'visemes' list")
        with self.lock:
            if self.manifest_path.exists():
                backup = self.manifest_path.with_name("visemes.json.bak")
                tmp = backup.with_name(".visemes.json.bak.part")
                shutil.copyfile(self.manifest_path, tmp)
                os.replace(tmp, backup)
            write_text_atomic(self.manifest_path, json.dumps(data, indent=1) + "\n")


def _page(token):
    template = resources.files("imagehead.label").joinpath("page.html").read_text(encoding="utf-8")
    return template.replace("__IMAGEHEAD_TOKEN__", token)


class _Handler(http.server.BaseHTTPRequestHandler):
    server: LabelServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass  # quiet: the terminal is the user's

    # --- guards -----------------------------------------------------------
    def _host_ok(self):
        allowed = {f"127.0.0.1:{self.server.port}", f"localhost:{self.server.port}"}
        if self.headers.get("Host") not in allowed:
            return False
        origin = self.headers.get("Origin")
        return origin is None or origin in {f"http://{host}" for host in allowed}

    def _send(self, status, body, content_type="application/json"):
        data = body if isinstance(body, bytes) else body.encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; img-src 'self' blob: data:; "
                         "style-src 'self' 'unsafe-inline'; script-src 'self' 'unsafe-inline'")
        self.end_headers()
        self.wfile.write(data)

    def _error(self, status, message):
        self._send(status, json.dumps({"error": message}))

    # --- routes -------------------------------------------------------------
    def do_GET(self):  # noqa: N802 - http.server's name
        if not self._host_ok():
            return self._error(403, "refused: foreign Host or Origin")
        parts = urlsplit(self.path)
        path = parts.path
        if path == "/":
            return self._send(200, _page(self.server.token), "text/html; charset=utf-8")
        if path == "/favicon.ico":
            return self._send(204, b"", "image/x-icon")
        if path == "/api/set":
            data = self.server.manifest()
            return self._send(200, json.dumps({"manifest": data, "checks": check_manifest(self.server.root, data)}))
        if path.startswith("/image/"):
            name = unquote(path[len("/image/"):])
            image = self.server.resolve_image(name)
            if image is None:
                return self._error(404, "no such image in this viseme set")
            return self._send_image(image)
        if path == "/api/preview":
            query = parse_qs(parts.query)
            return self._preview(query.get("label", [""])[0], float(query.get("alpha", ["0.5"])[0]))
        return self._error(404, "not found")

    def do_POST(self):  # noqa: N802
        if not self._host_ok():
            return self._error(403, "refused: foreign Host or Origin")
        if not hmac.compare_digest(self.headers.get("X-Imagehead-Token", ""), self.server.token):
            return self._error(403, "refused: missing or wrong session token")
        if urlsplit(self.path).path != "/api/save":
            return self._error(404, "not found")
        length = int(self.headers.get("Content-Length") or 0)
        if not 0 < length <= _MAX_BODY:
            return self._error(413, "body missing or too large")
        try:
            data = json.loads(self.rfile.read(length).decode("utf-8"))
            self.server.save(data)
        except (ValueError, InputError) as exc:
            return self._error(400, f"not saved: {exc}")
        return self._send(200, json.dumps({"saved": True, "checks": check_manifest(self.server.root, data)}))

    def _send_image(self, path):
        content_type = _BROWSER_SUFFIXES.get(path.suffix.lower())
        if content_type:
            return self._send(200, path.read_bytes(), content_type)
        # TIFF, EXR and 16-bit files: a PNG the browser can show.
        import cv2

        from ..visemes.images import read_image

        pixels = np.round(np.clip(read_image(path), 0, 1) * 255).astype(np.uint8)
        ok, encoded = cv2.imencode(".png", pixels[:, :, ::-1])
        return self._send(200, encoded.tobytes(), "image/png")

    def _preview(self, label, alpha):
        """Send a morph between the rest image and viseme `label` at `alpha`, from the saved manifest."""
        import cv2

        from ..animate import shape_model
        from ..render.frames import FrameRenderer
        from ..visemes import load_visemes

        try:
            visemes = load_visemes(self.server.root)
            model = shape_model(visemes)
            renderer = FrameRenderer(visemes, model, check_folds=False)
            alpha = float(np.clip(alpha, 0.0, 1.0))
            b = (1 - alpha) * model.project(visemes.geometry(visemes.rest)) + alpha * model.project(
                visemes.geometry(label))
            geometry = renderer.to_pixels(model.reconstruct(b))
            first, second = renderer.warp_images([visemes.rest, label], geometry)
            frame = cv2.addWeighted(first, 1 - alpha, second, alpha, 0.0)
        except InputError as exc:
            return self._error(400, f"no preview: {str(exc).splitlines()[0]}")
        if frame.dtype != np.uint8:
            frame = np.round(np.clip(frame, 0, 1) * 255).astype(np.uint8)
        ok, encoded = cv2.imencode(".png", frame[:, :, ::-1])
        return self._send(200, io.BytesIO(encoded.tobytes()).getvalue(), "image/png")


def serve(root, *, port=8765, open_browser=True, announce=None):
    """Run the labelling server until interrupted (Ctrl+C).

    Parameters
    ----------
    root : str or os.PathLike
    port : int
    open_browser : bool
        Open the page in the default browser.
    announce : callable, optional
        Called with the page's address once the server listens.
    """
    server = LabelServer(root, port)
    if announce is not None:
        announce(server.url)
    if open_browser:
        import webbrowser

        threading.Timer(0.5, webbrowser.open, args=(server.url,)).start()
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
