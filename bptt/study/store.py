"""The results store: one directory, one versioned schema, written atomically.

A store directory holds data files (``results.json``, ``trajectories.npz``, figures,
the side studies' JSON files) and ``manifest.json``, which names the schema
(:data:`SCHEMA`) and lists every file with its size and SHA-256. Readers go through
:func:`load` / :func:`read_json` / :func:`open_store`, which check the manifest;
a directory without one (a partial or older output) is refused with a message.

Writes are commits (:meth:`Store.commit`): every new file is written under a
temporary name and flushed, then a journal (``manifest.json.pending``, the new
manifest) is written atomically, the files are renamed into place and the journal
becomes the manifest. Interrupted before the journal exists, the old output is
untouched (the temporary files are swept by the next commit); interrupted after,
every new file is complete on disk and the next :func:`open_store` finishes the
renames. Either way a reader sees the old complete output or the new one.

A long run keeps its finished parts in ``<dir>/.partial/`` (:class:`Checkpoints`),
one atomically written file per part, so that a rerun with the same settings
resumes instead of recomputing them.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile

import numpy as np

from . import interrupt

__all__ = ["SCHEMA", "MANIFEST", "StoreError", "Store", "Checkpoints", "open_store",
           "check_writable", "load", "read_json", "write_atomic", "json_bytes", "npz_bytes", "adopt",
           "main"]

#: name and version of the on-disk schema; a reader refuses any other
SCHEMA = "bptt.study.store/1"
MANIFEST = "manifest.json"
_PENDING = MANIFEST + ".pending"
_TMP = ".tmp-"
PARTIAL = ".partial"


class StoreError(RuntimeError):
    """A directory that is not a complete store of this schema."""


def _sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync_dir(path):
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _temporary(d):
    """A new temporary file in ``d`` with the permissions ``open`` would give (not 0600)."""
    fd, tmp = tempfile.mkstemp(prefix=_TMP, dir=d)
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    return fd, tmp


def write_atomic(path, data: bytes):
    """Write ``data`` to ``path`` through a flushed temporary file and ``os.replace``; the
    directory is synced after the rename, so the rename itself survives a crash."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = _temporary(d)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(d)


def check_writable(path) -> str:
    """``path`` as an existing or creatable directory we can write into, checked before any
    work by creating and removing a file in it (or in its nearest existing parent)."""
    path = os.path.abspath(os.fspath(path))
    probe_dir = path
    while not os.path.exists(probe_dir):
        probe_dir = os.path.dirname(probe_dir)
    if not os.path.isdir(probe_dir):
        raise StoreError(f"{path}: {probe_dir} is not a directory")
    try:
        fd, tmp = tempfile.mkstemp(prefix=_TMP, dir=probe_dir)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise StoreError(f"{path}: cannot write in {probe_dir} ({exc.strerror})") from None
    return path


def _data_files(path):
    return [f for f in os.listdir(path) if not f.startswith(".") and f != MANIFEST
            and not f.startswith(_TMP) and f != _PENDING]


def _read_manifest(path) -> dict:
    mpath = os.path.join(path, MANIFEST)
    if not os.path.exists(mpath):
        extra = _data_files(path) if os.path.isdir(path) else []
        what = (f"holds {', '.join(sorted(extra)[:4])}{' ...' if len(extra) > 4 else ''} but no "
                f"{MANIFEST}: a partial output or one written before the store's schema "
                f"{SCHEMA!r}; write it anew (or, if it is known to be complete, "
                f"python -m bptt.study.store --adopt {path})") if extra else "is not a results store"
        raise StoreError(f"{path} {what}")
    with open(mpath) as fh:
        try:
            man = json.load(fh)
        except json.JSONDecodeError:
            raise StoreError(f"{mpath} is not valid JSON") from None
    if man.get("schema") != SCHEMA:
        raise StoreError(f"{path} has schema {man.get('schema')!r}; this version reads "
                         f"{SCHEMA!r} only (rerun the command that wrote it)")
    return man


def _recover(path):
    """Finish a commit whose journal was written (every new file is complete), or sweep the
    temporary files of one that never got that far."""
    pending = os.path.join(path, _PENDING)
    if os.path.exists(pending):
        with open(pending) as fh:
            man = json.load(fh)
        for name, entry in man["files"].items():
            tmp = entry.get("tmp")
            if tmp and os.path.exists(os.path.join(path, tmp)):
                os.replace(os.path.join(path, tmp), os.path.join(path, name))
        for entry in man["files"].values():
            entry.pop("tmp", None)
        write_atomic(os.path.join(path, MANIFEST),
                     json.dumps(man, indent=1, sort_keys=True).encode())
        os.unlink(pending)
    for f in os.listdir(path):
        if f.startswith(_TMP):
            os.unlink(os.path.join(path, f))


class Store:
    """A results directory of schema :data:`SCHEMA` (see the module docstring)."""

    def __init__(self, path, create=False):
        self.path = os.path.abspath(os.fspath(path))
        if create:
            check_writable(self.path)
            os.makedirs(self.path, exist_ok=True)
        elif not os.path.isdir(self.path):
            raise StoreError(f"{self.path} is not a directory (no results there yet?)")
        _recover(self.path)
        if create and not os.path.exists(os.path.join(self.path, MANIFEST)):
            if _data_files(self.path):
                _read_manifest(self.path)      # refuses: files of unknown origin, no manifest
            self._write_manifest({"schema": SCHEMA, "files": {}})
        self.manifest = _read_manifest(self.path)

    def _write_manifest(self, man):
        write_atomic(os.path.join(self.path, MANIFEST),
                     json.dumps(man, indent=1, sort_keys=True).encode())
        _fsync_dir(self.path)

    @property
    def files(self):
        return sorted(self.manifest["files"])

    def file(self, name) -> str:
        """Path of a listed file, its size and checksum verified."""
        entry = self.manifest["files"].get(name)
        if entry is None:
            raise StoreError(f"{self.path} has no {name!r} (files: {', '.join(self.files)})")
        p = os.path.join(self.path, name)
        if not os.path.exists(p) or os.path.getsize(p) != entry["size"] or _sha256(p) != entry["sha256"]:
            raise StoreError(f"{p} does not match {MANIFEST} (changed or damaged since it was "
                             "written); rerun the command that wrote it")
        return p

    def __contains__(self, name):
        return name in self.manifest["files"]

    def read_json(self, name):
        with open(self.file(name)) as fh:
            return json.load(fh)

    def read_npz(self, name):
        with np.load(self.file(name)) as z:
            return {k: z[k] for k in z.files}

    def commit(self, files: dict, remove=()):
        """Replace or add ``files`` (name -> bytes) and drop ``remove``, all at once."""
        interrupt.check()   # an interrupt swallowed earlier stops the run before any write
        bad = [n for n in files if os.path.basename(n) != n or n.startswith(".") or n == MANIFEST]
        if bad:
            raise ValueError(f"files must be plain file names, got {bad}")
        _recover(self.path)
        man = json.loads(json.dumps(self.manifest))
        for name in remove:
            man["files"].pop(name, None)
        for name, data in files.items():
            fd, tmp = _temporary(self.path)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            man["files"][name] = {"size": len(data), "sha256": hashlib.sha256(data).hexdigest(),
                                  "tmp": os.path.basename(tmp)}
        # the journal: from here on the commit is complete on disk and recovery rolls forward
        write_atomic(os.path.join(self.path, _PENDING),
                     json.dumps(man, indent=1, sort_keys=True).encode())
        _fsync_dir(self.path)
        _recover(self.path)
        for name in remove:
            p = os.path.join(self.path, name)
            if name not in files and os.path.exists(p):
                os.unlink(p)
        self.manifest = _read_manifest(self.path)


def json_bytes(obj) -> bytes:
    """JSON as the store writes it (indent 1, numpy scalars as floats)."""
    return json.dumps(obj, indent=1, default=float).encode()


def npz_bytes(arrays: dict) -> bytes:
    """A compressed ``.npz`` archive of ``arrays`` in memory."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def open_store(path) -> Store:
    """The complete store at ``path`` (refused with a ``StoreError`` otherwise)."""
    return Store(path)


def read_json(path, name):
    """One JSON file of the store at ``path``."""
    return open_store(path).read_json(name)


def load(path="results"):
    """``(results, records)`` of a paper run (:func:`bptt.study.paper.runner.run`): the
    figures of merit and the trajectory records keyed by case name."""
    st = open_store(path)
    results = st.read_json("results.json")
    recs = {}
    for key, v in st.read_npz("trajectories.npz").items():
        case, name = key.split("/", 1)
        recs.setdefault(case, {})[name] = v
    return results, recs


class Checkpoints:
    """Finished parts of a run in ``<store>/.partial/``, for resuming it.

    ``key`` (any JSON value: the run's settings) is written first; a directory with
    another key is cleared, so parts are only reused by a run of the same settings.
    Each part is one ``.npz`` (arrays, and a JSON object under ``"meta"``), written
    atomically: it is there complete or not at all."""

    def __init__(self, store: Store, key):
        self.path = os.path.join(store.path, PARTIAL)
        self.key = json.loads(json.dumps(key, default=float))
        kpath = os.path.join(self.path, "key.json")
        if os.path.isdir(self.path):
            try:
                with open(kpath) as fh:
                    same = json.load(fh) == self.key
            except (OSError, json.JSONDecodeError):
                same = False
            if not same:
                shutil.rmtree(self.path)
        os.makedirs(self.path, exist_ok=True)
        if not os.path.exists(kpath):
            write_atomic(kpath, json.dumps(self.key, indent=1).encode())
        self.resumed = []

    def _file(self, name):
        if not name.replace("_", "").replace("-", "").isalnum():
            raise ValueError(f"part name must be alphanumeric, got {name!r}")
        return os.path.join(self.path, name + ".npz")

    def get(self, name):
        """``(arrays, meta)`` of a finished part, or ``None``."""
        p = self._file(name)
        if not os.path.exists(p):
            return None
        with np.load(p) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
            meta = json.loads(str(z["meta"]))
        self.resumed.append(name)
        return arrays, meta

    def put(self, name, arrays: dict, meta):
        interrupt.check()
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta, default=float)),
                 **{k: np.asarray(v) for k, v in arrays.items()})
        write_atomic(self._file(name), buf.getvalue())

    def clear(self):
        shutil.rmtree(self.path, ignore_errors=True)


def adopt(path) -> Store:
    """Accept the data files of a directory written before the store's schema (the files as
    they are, in one commit of a manifest): for outputs known to be complete only."""
    path = os.path.abspath(os.fspath(path))
    if os.path.exists(os.path.join(path, MANIFEST)):
        return open_store(path)
    files = {}
    for name in sorted(_data_files(path)):
        with open(os.path.join(path, name), "rb") as fh:
            files[name] = fh.read()
    write_atomic(os.path.join(path, MANIFEST), json.dumps({"schema": SCHEMA, "files": {}}).encode())
    st = Store(path)
    st.commit(files)
    return st


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(prog="python -m bptt.study.store",
                                 description="Check a results store, or adopt an older output.")
    ap.add_argument("dir")
    ap.add_argument("--adopt", action="store_true",
                    help="write a manifest for the files of an output written before the "
                         "schema (only if that output is known to be complete)")
    a = ap.parse_args(argv)
    try:
        st = adopt(a.dir) if a.adopt else open_store(a.dir)
        for name in st.files:
            st.file(name)
    except StoreError as exc:
        ap.error(str(exc))
    print(f"{st.path}: schema {SCHEMA}, {len(st.files)} files, all checksums match")


if __name__ == "__main__":
    main()
