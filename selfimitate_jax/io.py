"""Small I/O helpers shared by every stage: atomic writes, reading .npz archives, progress bars."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from selfimitate_jax.errors import InputError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    Nothing partial is ever left at ``path``: on an exception the temporary file is removed. An
    unwritable destination is reported as :class:`InputError` before any work is done by the caller's
    ``with`` body only if the folder is missing or read-only.
    """
    path = Path(path)
    folder = _writable_folder(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=folder)
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp makes 0600; the result should read like any new file
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_text(path: str | os.PathLike, text: str) -> Path:
    """``text`` at ``path``, atomically (:func:`atomic_path`). Returns the path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def write_rows_csv(path: str | os.PathLike, rows: Iterable[dict], fields: tuple[str, ...]) -> Path:
    """``rows`` (dicts with every key of ``fields``) as a CSV at ``path``, atomically; floats with 4
    decimals. Returns the path."""
    import csv

    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.4f}" if isinstance(r[k], float) else r[k]) for k in fields})
    return path


def read_rows_csv(path: str | os.PathLike, texts: tuple[str, ...] = (), ints: tuple[str, ...] = ()) -> list[dict]:
    """The rows of a CSV that :func:`write_rows_csv` wrote, typed: the columns ``texts`` as strings,
    ``ints`` as ints, the others as floats; an empty cell (a None written) is None."""
    import csv

    def typed(k, v):
        if k in texts:
            return v
        return None if v == "" else int(v) if k in ints else float(v)

    with open(path, newline="") as f:
        return [{k: typed(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def _writable_folder(path: Path) -> Path:
    """The folder ``path`` would be written into; InputError if it is missing or read-only."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"cannot write {path}: folder {folder} is not writable")
    return folder


def check_creatable_folder(path: str | os.PathLike) -> Path:
    """Fail early if folder ``path`` cannot be created later (with its parents): it must be a folder
    already, or its nearest existing ancestor a writable folder. Nothing is created here."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{path} exists and is not a folder")
    base = path.absolute()
    while not base.exists():
        base = base.parent
    if not base.is_dir() or not os.access(base, os.W_OK):
        raise InputError(f"cannot create {path}: {base} is not a writable folder")
    return path


def check_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a :class:`Path` when it is a file; else an :class:`InputError` saying that it is a
    folder, that it does not exist, or that it is a pipe or a device, which the readers here do not take
    (``what``: "episode file", "library file", …)."""
    path = Path(path)
    if not path.is_file():
        state = ("is a folder" if path.is_dir() else "does not exist" if not path.exists() else
                 "is not a file but a pipe or a device: write it to a file and give that")
        raise InputError(f"{what} {path} {state}" if what else f"{path} {state}")
    return path


def input_kind(head: bytes, whole: bool = True) -> tuple[str, str]:
    """What a file's first bytes ``head`` (``whole``: the whole file) say it is, as ``(kind, suffix)`` (the
    suffix its readers go by): an .npz (a zip archive), an .npy (NumPy's magic), a text stream (UTF-8
    without NUL bytes; ``.csv`` where its first line that is not a comment holds a comma or a semicolon,
    else ``.txt``), else a video, which OpenCV recognises by its content (no suffix)."""
    if head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        return "an episode .npz", ".npz"
    if head.startswith(b"\x93NUMPY"):
        return "an .npy stream", ".npy"
    text = head.removeprefix(b"\xef\xbb\xbf")
    if b"\0" not in text:
        import codecs

        try:  # a character cut at the end of a full head is not an error
            lines = codecs.getincrementaldecoder("utf-8")().decode(text, final=whole).splitlines()
        except UnicodeDecodeError:
            lines = None
        if lines is not None:
            first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
            return "a text stream", ".csv" if ("," in first or ";" in first) else ".txt"
    return "a video", ""


def is_pipe(path: str | os.PathLike) -> bool:
    """Whether ``path`` is ``-`` (standard input) or a named pipe (what :func:`spooled_input` reads into a
    file); a path that does not exist is not."""
    import stat

    if str(path) == "-":
        return True
    try:
        return stat.S_ISFIFO(Path(path).stat().st_mode)
    except OSError:  # does not exist (or cannot be read): the readers' own check says which
        return False


@contextlib.contextmanager
def spooled_input(path: str | os.PathLike, what: str = "input") -> Iterator[tuple[Path, str | None]]:
    """``path`` as a file its readers can open more than once, and a line saying what was done (None where
    nothing was): ``(path, note)``.

    ``-`` (standard input) or a named pipe (``<(ffmpeg … -f matroska -)``, ``mkfifo``) is read to its end
    into a temporary folder, under the suffix its first bytes give (:func:`input_kind`), and removed
    after the ``with`` body; a video is read twice (its rate, then its frames) and seeked. Any other path
    is yielded as it is: a device (a camera's ``/dev/video0``, which never ends) is then its reader's
    :func:`check_file` error. A terminal as standard input or an empty pipe is an :class:`InputError`.
    """
    name = str(path)
    path = Path(path)
    if not is_pipe(path):
        yield path, None
        return
    source = "standard input" if name == "-" else f"{what} {name}"
    if name == "-" and sys.stdin.isatty():
        raise InputError(f"{what} '-' is standard input, which is a terminal: pipe a file into it "
                         "(cat FILE | selfimitate … -)")
    with tempfile.TemporaryDirectory(prefix="selfimitate-input-") as folder:
        spool = Path(folder) / ("stdin" if name == "-" else path.name)  # what the readers' messages name
        pipe = contextlib.nullcontext(sys.stdin.buffer) if name == "-" else open(path, "rb")
        with pipe as src, open(spool, "wb") as out, \
                progress(desc=f"reading {source}", unit="B", unit_scale=True) as bar:
            while chunk := src.read(1 << 20):
                out.write(chunk)
                bar.update(len(chunk))
        size = spool.stat().st_size
        if size == 0:
            raise InputError(f"{source} is empty (nothing came through the pipe)")
        with open(spool, "rb") as f:
            kind, suffix = input_kind(f.read(1 << 16), whole=size <= 1 << 16)
        if spool.suffix != suffix:  # the readers go by it ("": a video, which OpenCV knows by its content)
            spool = spool.rename(spool.with_suffix(suffix))
        unit = next(((d, u) for d, u in ((1e9, "GB"), (1e6, "MB"), (1e3, "kB")) if size >= d), (1, "bytes"))
        yield spool, f"{source} ({size / unit[0]:.3g} {unit[1]}) read as {kind} into {spool} (removed at the end)"


def check_writable(path: str | os.PathLike, *, inputs: Iterable = (), outputs: Iterable = ()) -> Path:
    """Fail early (before long work) if ``path`` cannot be written, or is, under any name, one of the
    command's ``inputs`` (writing it would destroy what the command reads) or its other ``outputs``
    (None entries are skipped)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"cannot write {path}: it is a folder")
    _writable_folder(path)
    for role, others in (("the input", inputs), ("the output", outputs)):
        for other in others:
            if other is None:
                continue
            both = path.exists() and Path(other).exists()
            if os.path.samefile(path, other) if both else path.resolve() == Path(other).resolve():
                raise InputError(f"cannot write {path}: it is {role} {other} (choose another file)")
    return path


def read_npz(path: str | os.PathLike, *, what: str = "an .npz archive",
             keys: Iterable[str] | None = None) -> tuple[dict, tuple[str, ...]]:
    """Read an ``.npz`` archive eagerly: ``(arrays, names)``.

    ``arrays`` holds the members named in ``keys`` that the archive has (all of them when ``keys`` is
    None), ``names`` every member's name, so the caller can say which required one is missing. Nothing
    is read lazily, so every way a file can be bad surfaces here, as one :class:`InputError` naming the
    path (and ``what`` it was expected to be): missing, not a zip archive (numpy's own message would
    suggest unpickling it), a damaged member (bad CRC, truncated data), or a member holding Python
    objects (pickled arrays are never loaded).
    """
    import numpy as np

    path = check_file(path, "")
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise InputError(f"cannot read {path} as {what}: not a zip archive of .npy arrays")
    key = None
    try:
        with np.load(path, allow_pickle=False) as z:
            names = tuple(z.files)
            wanted = names if keys is None else [k for k in keys if k in names]
            arrays = {}
            for key in wanted:
                arrays[key] = z[key]
    except ValueError as err:
        if "allow_pickle" in str(err) or "pickled" in str(err):
            where = f"member {key!r}" if key is not None else "it"
            raise InputError(f"cannot read {path} as {what}: {where} holds Python objects "
                             "(pickled arrays are not loaded)") from None
        raise InputError(f"cannot read {path} as {what}: member {key!r}: {err}") from None
    except Exception as err:  # noqa: BLE001 - zipfile.BadZipFile, zlib.error, EOFError, OSError
        where = f"member {key!r} is damaged" if key is not None else "damaged or truncated archive"
        raise InputError(f"cannot read {path} as {what}: {where} ({type(err).__name__}: {err})") from None
    return arrays, names


def npz_frame_rate(value, path) -> float:
    """An archive's ``fps`` entry as a float: one finite positive real number, else an :class:`InputError`
    naming ``path`` and the value."""
    import numpy as np

    fps = np.asarray(value)
    ok = fps.size == 1 and np.issubdtype(fps.dtype, np.number) and not np.issubdtype(fps.dtype, np.complexfloating)
    if not ok or not np.isfinite(fps.item()) or fps.item() <= 0:
        raise InputError(f"{path}: 'fps' must be one positive number, got {fps.tolist()!r}")
    return float(fps.item())


def progress(iterable=None, *, enabled: bool = True, **kwargs):
    """A tqdm progress bar on stderr; silent when ``enabled`` is false or ``SELFIMITATE_NO_PROGRESS`` is set."""
    from tqdm.auto import tqdm

    kwargs.setdefault("file", sys.stderr)
    kwargs.setdefault("dynamic_ncols", True)
    kwargs["disable"] = kwargs.get("disable", False) or not enabled or bool(os.environ.get("SELFIMITATE_NO_PROGRESS"))
    return tqdm(iterable, **kwargs)
