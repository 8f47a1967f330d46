"""Safe, atomic, versioned ``.npz`` records: the storage unit of episodes and clips.

A record is one ``.npz`` file holding named arrays plus a JSON ``meta`` string. It is read with
``allow_pickle=False`` (no code runs on load) and lazily (an array is read when asked for).
A directory of records carries ``format.json`` naming its format and version.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Generic, Iterator, Mapping, TypeVar

import numpy as np

from swim.atomic import atomic_path, atomic_write_text
from swim.errors import SwimError, reason


class DataFormatError(SwimError, ValueError):
    """A file that is not what its format says; the message names the file, the field and the fix."""


def write_record(path: Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], *, compress: bool = True) -> None:
    """Write ``arrays`` and ``meta`` (JSON) to ``path`` atomically."""
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    if "meta" in payload:
        raise ValueError("'meta' is reserved for the JSON metadata")
    payload["meta"] = np.array(json.dumps(dict(meta), sort_keys=True))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            (np.savez_compressed if compress else np.savez)(fh, **payload)


class Record:
    """A lazily read ``.npz`` record. ``record["rgb"]`` reads one array; ``record.meta`` the metadata."""

    def __init__(self, path: Path, required: tuple[str, ...] = ()) -> None:
        self.path = Path(path)
        try:
            npz = np.load(self.path, allow_pickle=False)
        except Exception as exc:  # numpy and zipfile raise many types for a damaged file; all mean the same here
            raise DataFormatError(f"{self.path}: not a readable .npz record ({reason(exc)}); delete it and rerun the stage "
                                  "that wrote it") from exc
        if not isinstance(npz, np.lib.npyio.NpzFile):
            raise DataFormatError(f"{self.path}: holds a single .npy array, not an .npz record of named fields")
        self._npz = npz
        missing = [k for k in (*required, "meta") if k not in self._npz.files]
        if missing:
            self._npz.close()
            raise DataFormatError(f"{self.path}: missing field(s) {missing}; present: {sorted(self._npz.files)}")

    @property
    def meta(self) -> dict[str, Any]:
        try:
            meta = json.loads(str(self._npz["meta"]))
        except Exception as exc:  # a damaged member (zlib, CRC) or text that is not JSON
            raise DataFormatError(f"{self.path}: field 'meta' is not valid JSON ({reason(exc)})") from exc
        if not isinstance(meta, dict):
            raise DataFormatError(f"{self.path}: field 'meta' holds a {type(meta).__name__}, expected a JSON object")
        return meta

    @property
    def fields(self) -> list[str]:
        return [k for k in self._npz.files if k != "meta"]

    def __contains__(self, key: str) -> bool:
        return key in self._npz.files

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._npz.files:
            raise DataFormatError(f"{self.path}: no field {key!r}; present: {self.fields}")
        try:
            return self._npz[key]
        except Exception as exc:  # zlib.error, BadZipFile (CRC), ValueError (header), MemoryError (a damaged shape), ...
            raise DataFormatError(f"{self.path}: field {key!r} is corrupt ({reason(exc)})") from exc

    def close(self) -> None:
        self._npz.close()

    def __enter__(self) -> "Record":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


T = TypeVar("T")


class RecordDataset(Generic[T]):
    """Lazy read access to record files: the index is the list ``paths``, a record is read (by ``read``) when asked for."""

    def __init__(self, paths: list[Path], read: Callable[[Path], T]) -> None:
        self.paths = paths
        self._read = read
        self._checked = False

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> T:
        return self._read(self.paths[i])

    def __iter__(self) -> Iterator[T]:
        for path in self.paths:
            yield self._read(path)

    def check(self) -> None:
        """Read and validate every record once (later calls return at once); raises DataFormatError naming the file."""
        if not self._checked:
            for path in self.paths:
                self._read(path)
            self._checked = True


def write_format(root: Path, name: str, version: int, **extra: Any) -> None:
    """Create ``root/format.json`` (or check an existing one matches)."""
    root.mkdir(parents=True, exist_ok=True)
    path = root / "format.json"
    if path.exists():
        check_format(root, name, version)
        return
    atomic_write_text(path, json.dumps({"format": name, "version": version, **extra}, indent=2, sort_keys=True) + "\n")


def check_format(root: Path, name: str, version: int) -> dict[str, Any]:
    """Read ``root/format.json`` and check it names ``name`` at ``version``."""
    path = root / "format.json"
    if not root.is_dir():
        raise DataFormatError(f"{root}: no such directory")
    if not path.exists():
        raise DataFormatError(f"{root}: no format.json; this is not a {name} directory")
    return read_format_file(path, name, version)


def read_json_object(path: Path) -> dict[str, Any]:
    """The JSON object in ``path``; a :class:`DataFormatError` if it is unreadable, not JSON or not an object."""
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError) as exc:  # unreadable, not UTF-8, not JSON
        raise DataFormatError(f"{path}: invalid JSON ({reason(exc)})") from exc
    if not isinstance(info, dict):
        raise DataFormatError(f"{path}: holds a {type(info).__name__}, expected a JSON object")
    return info


def read_format_file(path: Path, name: str, version: int) -> dict[str, Any]:
    """The JSON object in ``path``, checked to say ``"format": name`` and ``"version": version``."""
    info = read_json_object(path)
    if info.get("format") != name:
        raise DataFormatError(f"{path}: format is {info.get('format')!r}, expected {name!r}")
    if info.get("version") != version:
        raise DataFormatError(
            f"{path}: {name} version {info.get('version')!r}; this swim reads version {version}. "
            "Regenerate the data with this version of swim."
        )
    return info
