"""Reading a text stream and its JSON sidecar, as :func:`selfimitate_jax.streams.load_stream` does.

- :func:`read_text`: the numbers of a ``.dat``/``.txt`` (whitespace) or ``.csv`` file, its ``# key: value``
  comment metadata and its header's names and units, as spreadsheets and loggers write them.
- :func:`metadata_file` / :func:`read_sidecar`: the JSON sidecar ``FILE.json`` or ``STEM.json`` beside a
  stream, and its keys (a JSON holding ``segments``, ``segment``'s output, is none).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError

_HEADER_UNIT = re.compile(r"^\s*(?P<name>.*?)\s*[\[(]\s*(?P<unit>[^\])]*?)\s*[\])]\s*$")
_COMMENT_META = re.compile(
    r"^#\s*(?P<key>fps|units|channels|channel_names|time_column)\s*[:=]\s*(?P<val>.+?)\s*$", re.IGNORECASE)


def _sidecar_file(path: Path) -> tuple[Path, dict] | None:
    """The stream's JSON metadata ``FILE.json`` or ``STEM.json`` and its contents, if there is one. A JSON
    holding ``segments`` is the stream's segmentation, not its metadata (``selfimitate segment walk.csv
    --out walk.json`` writes one, which ``learn walk.csv --segments walk.json`` then reads): passed over."""
    for cand in (path.with_name(path.name + ".json"), path.with_suffix(".json")):
        if cand.is_file():
            try:
                meta = json.loads(cand.read_text())
            except (OSError, ValueError) as err:
                raise InputError(f"metadata file {cand} is not readable JSON: {err}") from None
            if not isinstance(meta, dict):
                raise InputError(f"metadata file {cand} must hold a JSON object")
            if "segments" not in meta:
                return cand, meta
    return None


def metadata_file(path) -> Path | None:
    """The JSON sidecar a stream's metadata is read from (:func:`selfimitate_jax.streams.load_stream`),
    None if it has none."""
    found = _sidecar_file(Path(path))
    return None if found is None else found[0]


def read_sidecar(path: Path) -> dict:
    """The stream's JSON metadata (:func:`metadata_file`'s contents), ``{}`` without one; a key it does not
    know is an :class:`InputError`."""
    found = _sidecar_file(path)
    if found is None:
        return {}
    cand, meta = found
    unknown = set(meta) - {"fps", "channel_names", "units", "description", "time_column"}
    if unknown:
        raise InputError(f"metadata file {cand} has unknown keys {sorted(unknown)}; "
                         "valid: fps, channel_names, units, description, time_column")
    return meta


def _csv_delimiter(lines) -> str:
    """``,``, or ``;`` for a CSV whose first row that is not a comment has a ``;`` and no ``,`` (a
    spreadsheet's export where the comma is the decimal mark)."""
    first = next((ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")), "")
    return ";" if ";" in first and "," not in first else ","


def read_text(path: Path, delimiter: str | None) -> tuple[np.ndarray, dict, list[str] | None, list[str] | None]:
    """Numbers, comment metadata, and header names/units of a text stream.

    As spreadsheets and loggers write them: a byte-order mark is dropped, fields may be quoted, a
    delimiter ending every line (an empty last column) is dropped, and a CSV may be ``;``-separated with
    decimal commas (:func:`_csv_delimiter`). A first row of names is a header (in a whitespace-separated
    file, a row of names only)."""
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"cannot read {path}: {err}") from None
    if delimiter == ",":
        delimiter = _csv_delimiter(lines)
    meta: dict = {}
    rows: list[list[float]] = []
    names = units = None
    width = None
    for lineno, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            m = _COMMENT_META.match(line)
            if m:
                key = m.group("key").lower()
                meta["channel_names" if key.startswith("channel") else key] = m.group("val")
            continue
        if delimiter and line.endswith(delimiter):
            line = line[:-1]
        fields = [f.strip().strip('"').strip("'").strip() for f in (line.split(delimiter) if delimiter
                                                                    else line.split())]
        if delimiter == ";":
            fields = [f.replace(",", ".") for f in fields]
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            # a header: the first row, in a CSV with a name anywhere, in a whitespace file names only
            if not rows and names is None and (delimiter or not any(_is_float(f) for f in fields)):
                parsed = [_HEADER_UNIT.match(f) for f in fields]
                names = [p.group("name") if p else f for p, f in zip(parsed, fields)]
                if any(parsed):
                    units = [p.group("unit") if p else "?" for p in parsed]
                continue
            bad = next(f for f in fields if not _is_float(f))
            raise InputError(f"{path}:{lineno}: {bad!r} is not a number") from None
        if width is None:
            width = len(vals)
        elif len(vals) != width:
            raise InputError(f"{path}:{lineno}: {len(vals)} values, expected {width} as on the first row")
        rows.append(vals)
    if not rows:
        raise InputError(f"{path} holds no frames")
    return np.asarray(rows, np.float64), meta, names, units


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
