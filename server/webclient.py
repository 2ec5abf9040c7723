"""The browser client over plain HTTP on the display server's own port.

`WebClient.respond` is the websocket server's `process_request` hook for requests that are no
websocket upgrade: GET `/` is the page, `/hypercave.js` (and its source map) the bundle built
from `client/web` (npm ci and esbuild, run by `make`), `/client.json` the Python viewer's key
table, look and shaders (`client.webassets`, written by the same build) and `/vocabulary.json`
the protocol's tables (`protocol.display.vocabulary`): the page carries no copy of either.
Only those names are served (no path from the request reaches the file system); anything
else is 404, a method other than GET or HEAD 405. When the bundle was never built the page
says so and how to build it (503), rather than a blank screen.

The files are found as package data of `client` (`client/web/index.html`, `client/web/dist/`),
so an editable checkout and an installed wheel both serve them.
"""

from __future__ import annotations

import json
import logging
from http import HTTPStatus
from importlib import resources
from typing import Any

from protocol.display.vocabulary import vocabulary

log = logging.getLogger("hypercave.web")

#: URL path -> (file under client/web, content type); the only files served.
FILES: dict[str, tuple[str, str]] = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/hypercave.js": ("dist/hypercave.js", "text/javascript; charset=utf-8"),
    "/hypercave.js.map": ("dist/hypercave.js.map", "application/json"),
    "/client.json": ("dist/client.json", "application/json"),
}
VOCABULARY_PATH = "/vocabulary.json"
BUILD_HINT = ("the web client is not built: run `make venv` in the checkout (it runs npm ci "
              "and the build in client/web), or `npm ci && npm run build` in client/web")


def web_root() -> Any:
    """Where the page and its built modules live (a Traversable of the `client` package)."""
    return resources.files("client").joinpath("web")


def is_built(root: Any = None) -> bool:
    """Whether the bundle and the viewer's tables the page loads exist."""
    dist = (root or web_root()).joinpath("dist")
    return dist.joinpath("hypercave.js").is_file() and dist.joinpath("client.json").is_file()


class WebClient:
    """Answers plain HTTP requests with the page, its bundle and the protocol vocabulary."""

    def __init__(self, root: Any = None) -> None:
        self.root = root if root is not None else web_root()
        self.vocabulary = json.dumps(vocabulary()).encode()
        self.requests = 0
        self.not_found = 0

    def body(self, path: str) -> tuple[HTTPStatus, str, bytes]:
        """(status, content type, body) of a GET of `path` (the query string ignored)."""
        path = path.split("?", 1)[0].split("#", 1)[0]
        if path == VOCABULARY_PATH:
            return HTTPStatus.OK, "application/json", self.vocabulary
        entry = FILES.get(path)
        if entry is None:
            self.not_found += 1
            return HTTPStatus.NOT_FOUND, "text/plain; charset=utf-8", \
                f"not found: {path[:200]}\n".encode()
        name, content_type = entry
        if name.startswith("dist/") and not is_built(self.root):
            return HTTPStatus.SERVICE_UNAVAILABLE, "text/plain; charset=utf-8", \
                f"{BUILD_HINT}\n".encode()
        data = self.root.joinpath(*name.split("/")).read_bytes()
        if name == "index.html" and not is_built(self.root):
            # the page would load no script: show the operator what to do instead
            data = (f"<!doctype html><meta charset=utf-8><title>hypercave</title>"
                    f"<p>{BUILD_HINT}</p>").encode()
            return HTTPStatus.SERVICE_UNAVAILABLE, content_type, data
        return HTTPStatus.OK, content_type, data

    def respond(self, connection: Any, request: Any) -> Any:
        """The websocket server's answer to one plain HTTP request (a websockets Response)."""
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        self.requests += 1
        method = getattr(request, "method", "GET")
        if method not in ("GET", "HEAD"):
            status, ctype, data = (HTTPStatus.METHOD_NOT_ALLOWED, "text/plain; charset=utf-8",
                                   b"only GET\n")
        else:
            status, ctype, data = self.body(request.path)
        headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(data))),
                           ("Cache-Control", "no-cache"),
                           ("X-Content-Type-Options", "nosniff"),
                           ("Connection", "close")])
        if status != HTTPStatus.OK:
            log.info("HTTP %s %s: %d", method, request.path[:200], status.value)
        return Response(status.value, status.phrase, headers, data)
