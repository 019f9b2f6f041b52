"""Small shared helpers: atomic file writes, reading a user's JSON file with a clear error."""
from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from pathlib import Path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write to a temporary file in the same folder, then rename: never a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode())


MAX_JSON_BYTES = 1 << 30  # a user's JSON file larger than this is refused before reading


def read_json(path: str | os.PathLike, max_bytes: int = MAX_JSON_BYTES):
    """Parse a user's JSON file (UTF-8); anything else is an InstanceError naming it: not a regular
    file (checked before reading, so a FIFO or a device never hangs), too large, not UTF-8, not
    JSON, nested too deeply, or holding a non-finite number (NaN, Infinity, 1e999)."""
    from .errors import InstanceError

    path = Path(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise InstanceError(path, "(file)", f"is {kind}")
        if st.st_size > max_bytes:
            raise InstanceError(path, "(file)", f"is {st.st_size / 2**20:.0f} MiB, more than the "
                                                f"{max_bytes / 2**20:.0f} MiB allowed")
        raw = path.read_bytes()
    except OSError as exc:
        raise InstanceError(path, "(file)", exc.strerror or str(exc)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InstanceError(path, "(file)", f"not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InstanceError(path, "(file)", f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise InstanceError(path, "(file)", "JSON nested too deeply") from None
    bad = first_non_finite(data)
    if bad is not None:
        field, value = bad
        raise InstanceError(path, field, f"must be a finite number (got {value})")
    return data


def first_non_finite(data, limit: int = 50_000_000):
    """(field path, value) of the first NaN or infinite number in a parsed JSON document, or None."""
    stack = [("", data)]
    seen = 0
    while stack and seen < limit:
        field, node = stack.pop()
        seen += 1
        if isinstance(node, float):
            if not math.isfinite(node):
                return field or "(top level)", node
        elif isinstance(node, dict):
            stack.extend((f"{field}.{k}" if field else str(k), v) for k, v in reversed(list(node.items())))
        elif isinstance(node, list):
            if node and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in node):
                for i, x in enumerate(node):
                    if isinstance(x, float) and not math.isfinite(x):
                        return f"{field}[{i}]", x
                seen += len(node)
            else:
                stack.extend((f"{field}[{i}]", v) for i, v in reversed(list(enumerate(node))))
    return None
