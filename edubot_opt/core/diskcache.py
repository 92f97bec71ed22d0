"""CasADi Functions cached on disk across processes, keyed by what determines them.

Building the unrolled Runge-Kutta graphs of a model takes seconds in a fresh
process; loading the same Function serialised by CasADi
(:meth:`casadi.Function.serialize`) takes milliseconds. :func:`cached_function`
returns the Function stored under a key, or builds it, stores it and returns it.

The key is a SHA-256 digest of everything the caller says determines the graph
(:func:`digest`: CasADi Functions enter by their serialisation, so two models
with different equations never share an entry, whatever their names), plus the
CasADi version, the package version and the entry format. An entry holds its key,
the Function's signature and a checksum of its payload; a truncated, corrupt or
foreign entry, or one whose Function does not have the expected signature, is
ignored and rebuilt. Entries are written atomically
(:func:`edubot_opt.core.files.write_atomic`), so concurrent processes can only
replace a complete entry by another complete one. Nothing is pickled.

Where: ``$EDUBOT_OPT_CACHE`` if set, else ``$XDG_CACHE_HOME/edubot_opt`` (default
``~/.cache/edubot_opt``); ``EDUBOT_OPT_CACHE=off`` disables the cache (every
Function is built). The folder may be deleted at any time.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import sys
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from edubot_opt.core.files import write_atomic

__all__ = ["ENV_VAR", "cache_folder", "digest", "source_digest", "signature",
           "cached_function"]

#: environment variable naming the cache folder (``off`` disables the cache)
ENV_VAR = "EDUBOT_OPT_CACHE"
#: values of :data:`ENV_VAR` that disable the cache
OFF_VALUES = ("off", "0", "no", "false", "none")
#: format of an entry; part of every key, so a new format never reads an old entry
FORMAT = "edubot_opt.diskcache/1"
_MAGIC = b"EDUBOT-OPT-CASADI-FUNCTION\n"


def cache_folder() -> Path | None:
    """The folder of the Function cache, or ``None`` when it is turned off."""
    value = os.environ.get(ENV_VAR)
    if value is not None and value.strip():
        if value.strip().lower() in OFF_VALUES:
            return None
        return Path(value).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "edubot_opt"


def _part(x) -> object:
    """A JSON-ready, type-tagged form of one key part (Functions by a digest of their text)."""
    if isinstance(x, ca.Function):
        return ["function", hashlib.sha256(x.serialize().encode()).hexdigest()]
    if isinstance(x, np.ndarray):
        a = np.ascontiguousarray(x)
        return ["array", str(a.dtype), list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]
    if isinstance(x, (bool, type(None), str)):
        return x
    if isinstance(x, (int, np.integer)):
        return ["int", int(x)]
    if isinstance(x, (float, np.floating)):
        return ["float", float(x).hex()]
    if isinstance(x, (tuple, list)):
        return [_part(y) for y in x]
    raise TypeError(f"cannot key a disk-cache entry by {type(x).__name__} {x!r}")


def _package_version() -> str:
    """``edubot_opt.__version__``, read from the loaded package (always loaded before this
    module: importing it here would make ``core`` import the layers above)."""
    return str(getattr(sys.modules.get("edubot_opt"), "__version__", ""))


def digest(*parts) -> str:
    """SHA-256 hex digest of ``parts`` (str, int, float, bool, None, arrays,
    CasADi Functions and nested tuples/lists of them), with the CasADi and
    package versions and the entry format."""
    blob = json.dumps([FORMAT, ca.__version__, _package_version(), [_part(p) for p in parts]],
                      separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


@functools.cache
def source_digest(*module_files: str) -> str:
    """Digest of the source files that build a graph (a key part: edited code is rebuilt)."""
    h = hashlib.sha256()
    for f in module_files:
        h.update(Path(f).read_bytes())
    return h.hexdigest()


def signature(f: ca.Function) -> list:
    """``[name, [[input, rows, cols]...], [[output, rows, cols]...]]`` of a Function."""
    return [f.name(),
            [[f.name_in(i), *f.size_in(i)] for i in range(f.n_in())],
            [[f.name_out(i), *f.size_out(i)] for i in range(f.n_out())]]


def _entry_path(folder: Path, kind: str, key: str) -> Path:
    return folder / "functions" / f"{kind}-{key}.casadi"


def _load(path: Path, kind: str, key: str, expect: Callable[[list], bool] | None):
    """The Function of the entry at ``path``, or ``None`` if it is missing or unusable."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        if not data.startswith(_MAGIC):
            return None
        head, _, payload = data[len(_MAGIC):].partition(b"\n")
        meta = json.loads(head)
        if (meta.get("format") != FORMAT or meta.get("kind") != kind or meta.get("key") != key
                or meta.get("sha256") != hashlib.sha256(payload).hexdigest()):
            return None
        f = ca.Function.deserialize(zlib.decompress(payload).decode())
        sig = signature(f)
        if sig != meta.get("signature") or (expect is not None and not expect(sig)):
            return None
        return f
    except Exception:  # noqa: BLE001 - any unreadable entry is a miss, and is rebuilt
        return None


def _store(path: Path, kind: str, key: str, f: ca.Function) -> None:
    payload = zlib.compress(f.serialize().encode(), 1)
    meta = {"format": FORMAT, "kind": kind, "key": key, "casadi": ca.__version__,
            "signature": signature(f), "sha256": hashlib.sha256(payload).hexdigest()}
    blob = _MAGIC + json.dumps(meta, separators=(",", ":")).encode() + b"\n" + payload
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda fh: fh.write(blob), binary=True)
    except OSError:
        pass  # a read-only or full disk only costs the next process the build


def cached_function(kind: str, key_parts: Sequence, build: Callable[[], ca.Function],
                    expect: Callable[[list], bool] | None = None) -> ca.Function:
    """The Function stored under ``(kind, key_parts)``, else ``build()`` (then stored).

    Parameters
    ----------
    kind
        What is cached (a file-name prefix, e.g. ``'rk_flow'``; letters, digits, ``_``).
    key_parts
        Everything that determines the Function (see :func:`digest`).
    build
        Builds the Function when no usable entry exists.
    expect
        Optional check of a loaded Function's :func:`signature` (a loaded Function
        failing it is rebuilt).

    Returns
    -------
    casadi.Function
        Loaded or built; either way it evaluates bit-identically.
    """
    if not kind.replace("_", "").isalnum():
        raise ValueError(f"kind = {kind!r} is invalid: must be letters, digits and '_'")
    folder = cache_folder()
    if folder is None:
        return build()
    key = digest(kind, *key_parts)
    path = _entry_path(folder, kind, key)
    f = _load(path, kind, key, expect)
    if f is None:
        f = build()
        _store(path, kind, key, f)
    return f
