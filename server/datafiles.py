"""Objects from files that a control client names: only inside the operator's data folder.

A control client may ask for `file:NAME`. The server opens it only when the operator named a
data folder (`[scene] data_dir`); NAME is then a path relative to that folder. Refused, without
reading a byte: no data folder, an absolute name, a `..` step, a name whose real path (symlinks
followed) leaves the folder, anything but a regular file (a FIFO, a device such as /dev/zero, a
directory), a file over `max_bytes`. Reading re-checks the open file (`read_file_bytes`), so a
file swapped or grown after the check is refused too.

Each refusal carries two texts: `public`, which names nothing of the server's file system and
is what the client is told, and `detail`, for the operator's log.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from server.fourd.mesh import GeometryError
from server.fourd.readers import MAX_FILE_BYTES, parse_shape, read_file_bytes
from server.fourd.shapes.base import Shape

#: The prefix of an object name that is a file.
FILE_PREFIX = "file:"


def public_name(name: str) -> str:
    """An object's name as clients may see it: a file object by its file's name alone (the
    operator's `--scene file:/srv/x/y.off` is `file:y.off` in welcome and status), within
    the protocol's 64 characters."""
    if not name.startswith(FILE_PREFIX):
        return name
    return (FILE_PREFIX + PurePosixPath(name[len(FILE_PREFIX):]).name)[:64]


class ObjectRefused(Exception):
    """A file object the server will not open or cannot read: `public` for the client (no
    path, no content), `detail` for the operator's log; `code` is the display error code."""

    def __init__(self, code: str, public: str, detail: str) -> None:
        super().__init__(detail)
        self.code = code
        self.public = public
        self.detail = detail


@dataclass(frozen=True)
class DataFolder:
    """The operator's folder of object files (None: file objects from clients are refused)."""

    root: Path | None = None
    max_bytes: int = MAX_FILE_BYTES

    def check(self, name: str) -> tuple[Path, os.stat_result]:
        """The real path and stat of `file:NAME` inside the folder, or ObjectRefused."""
        from protocol.display import ErrorCode

        def refuse(public: str, detail: str) -> ObjectRefused:
            return ObjectRefused(ErrorCode.OBJECT_REFUSED, f"object {name!r} refused: {public}",
                                 f"object {name!r} refused: {detail}")

        rel = name[len(FILE_PREFIX):] if name.startswith(FILE_PREFIX) else name
        if self.root is None:
            raise refuse("this server takes no file objects from clients",
                         "no [scene] data_dir is set, so no file is opened for a client")
        parts = PurePosixPath(rel).parts
        if (not rel or "\x00" in rel or "\\" in rel or rel.startswith(("/", "~"))
                or ".." in parts or (len(rel) > 1 and rel[1] == ":")):
            raise refuse("a file object is a path inside the data folder, without '..'",
                         f"{rel!r} is not a plain relative path")
        root = self.root.resolve()
        try:
            real = (root / rel).resolve(strict=True)
        except (OSError, RuntimeError):
            raise refuse("no such file in the data folder",
                         f"{root / rel} does not exist") from None
        if not real.is_relative_to(root):
            raise refuse("no such file in the data folder",
                         f"{root / rel} leads to {real}, outside the data folder {root}")
        try:
            st = os.stat(real)
        except OSError as exc:
            raise refuse("no such file in the data folder",
                         f"{real}: {exc.strerror or exc}") from None
        if not stat.S_ISREG(st.st_mode):
            raise refuse("not a regular file", f"{real} is not a regular file")
        if st.st_size > self.max_bytes:
            raise refuse(f"larger than the limit of {self.max_bytes} bytes",
                         f"{real} has {st.st_size} bytes, over the limit of {self.max_bytes}")
        return real, st

    def load(self, name: str) -> Shape:
        """Check `file:NAME`, read it within the limit and parse it; ObjectRefused if not.

        A file that cannot be parsed is `object_unreadable`; the log's detail names its path
        and line but quotes nothing of it (a client chose it, not the operator).
        """
        from protocol.display import ErrorCode

        real, st = self.check(name)
        try:
            return parse_shape(read_file_bytes(real, self.max_bytes, expect=st), str(real))
        except (GeometryError, MemoryError) as exc:
            why = getattr(exc, "without_content", None) or str(exc) or type(exc).__name__
            raise ObjectRefused(
                ErrorCode.OBJECT_UNREADABLE,
                f"object {name!r} cannot be read as a 4D mesh (the server's log says why)",
                f"object {name!r}: {why}") from None
