"""A loopback HTTP server of published-weights zips, for the download tests.

`zip_checkpoints` packs authors'-format checkpoints into a zip inside a
subfolder, as the authors' zips may hold them (`write_published_zips` writes
the two the tests serve); `WeightsServer` serves a folder of such zips on 127.0.0.1 (a random free port) from a thread, counts the
requests and can break its transfers the two ways a download goes wrong.
"""

import functools
import http.server
import os
import pathlib
import threading
import zipfile

# The environment variable of the module under test that replaces the authors' URLs.
from pwoc3d_keras.models.pretrained import TEST_BASE_URL_VARIABLE

CHECKPOINT_SUFFIXES = (".index", ".data-00000-of-00001")


def zip_checkpoints(path, checkpoints, folder="data"):
    """Write the zip `path` holding `folder/STEM.index` and `.data-*` for each STEM -> prefix."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zipped:
        zipped.writestr(f"{folder}/", "")
        for stem, prefix in checkpoints.items():
            for suffix in CHECKPOINT_SUFFIXES:
                zipped.write(prefix + suffix, f"{folder}/{stem}{suffix}")
    return pathlib.Path(path)


def write_published_zips(folder, recipe_checkpoint):
    """The KITTI zip with both recipe checkpoints, the FlyingThings3D one without -noocc.

    `recipe_checkpoint` is the fixture of that name (variant -> prefix).
    """
    zip_checkpoints(pathlib.Path(folder) / "pwoc3d-kitti.zip", {
        "pwoc3d-kitti": recipe_checkpoint("occ"), "pwoc3d-kitti-noocc": recipe_checkpoint("noocc")})
    zip_checkpoints(pathlib.Path(folder) / "pwoc3d-ft3d.zip", {"pwoc3d-ft3d": recipe_checkpoint("occ")})
    return folder


class _Handler(http.server.SimpleHTTPRequestHandler):
    def __init__(self, *args, server_state, **kwargs):
        self.server_state = server_state
        super().__init__(*args, **kwargs)

    def log_message(self, format, *args):
        """Silent: the tests read the request count instead."""

    def do_GET(self):
        self.server_state.requests.append(self.path)
        mode = self.server_state.mode
        if mode == "serve":
            return super().do_GET()
        if mode == "endless":
            # No length, and data until the client hangs up.
            self.send_response(200)
            self.send_header("Content-Type", "application/zip")
            self.end_headers()
            try:
                for _ in range(1 << 16):
                    self.wfile.write(b"\0" * (1 << 16))
            except (BrokenPipeError, ConnectionResetError):
                pass
            self.close_connection = True
            return
        if mode == "oversize":
            # A length past any limit, announced before a few bytes.
            self.send_response(200)
            self.send_header("Content-Length", str(1 << 40))
            self.end_headers()
            self.wfile.write(b"PK")
            self.close_connection = True
            return
        body = pathlib.Path(self.directory, self.path.lstrip("/")).read_bytes()
        half = body[: len(body) // 2]
        self.send_response(200)
        self.send_header("Content-Type", "application/zip")
        # "interrupted": the promised length, then the connection drops mid-way;
        # "truncated": a complete transfer of a cut-off file.
        self.send_header("Content-Length", str(len(body) if mode == "interrupted" else len(half)))
        self.end_headers()
        self.wfile.write(half)
        self.wfile.flush()
        self.close_connection = True


class WeightsServer:
    """Serve the files of `folder` at http://127.0.0.1:PORT/NAME until `stop()`.

    `mode`: "serve" (the files), "interrupted" or "truncated" (see `_Handler`),
    "endless" (no length, data until the client hangs up) or "oversize" (a
    length of 1 TiB announced).
    `requests` lists the paths asked for.
    """

    def __init__(self, folder, mode="serve"):
        self.mode = mode
        self.requests = []
        handler = functools.partial(_Handler, directory=os.fspath(folder), server_state=self)
        self._server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.base_url = f"http://127.0.0.1:{self._server.server_address[1]}"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)
        self._thread.start()

    def environment(self):
        """The environment variable that points the package at this server."""
        return {TEST_BASE_URL_VARIABLE: self.base_url}

    def stop(self):
        """Shut down; afterwards connections to the port are refused."""
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def serve(folder, monkeypatch, mode="serve"):
    """A `WeightsServer` of `folder` in `mode`, the package pointed at it through `monkeypatch`."""
    server = WeightsServer(folder, mode)
    for name, value in server.environment().items():
        monkeypatch.setenv(name, value)
    return server


def cache_files():
    """The names of everything in the published weights' cache folder, sorted."""
    from pwoc3d_keras.models.pretrained import cache_folder

    folder = cache_folder()
    return sorted(p.name for p in folder.rglob("*")) if folder.exists() else []
