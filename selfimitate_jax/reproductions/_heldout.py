"""Pieces shared by the held-out reports (frame_rates, camera_placement, flicker, pauses, ...): their rows
are one episode each, with ``group``, ``speed``, ``acc_start``, ``acc_end``, ``f1``, ``segments`` and
``actions``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

SCORED = ("acc_start", "acc_end", "f1")


def rounded(rows: list[dict], digits: int = 4) -> list[dict]:
    """The rows with their floats rounded as the CSV writes them, so that a report made from a committed
    CSV is the committed report to the byte."""
    return [{k: round(v, digits) if isinstance(v, float) else v for k, v in r.items()} for r in rows]


def mean_by(rows: list[dict], key: tuple[str, ...], means: tuple[str, ...] = SCORED,
            first: tuple[str, ...] = ()) -> list[dict]:
    """One dict per distinct value of the fields ``key``, in the order met: those fields, the fields
    ``first`` from its first row, the means of ``means`` over its episodes, ``score`` (start % + end %)
    / 200 + F1, ``segments`` (one count per episode) and ``actions`` (summed)."""
    out = []
    for value in dict.fromkeys(tuple(r[f] for f in key) for r in rows):
        sel = [r for r in rows if tuple(r[f] for f in key) == value]
        m = {f: float(np.mean([r[f] for r in sel])) for f in means}
        out.append({**dict(zip(key, value)), **{f: sel[0][f] for f in first}, **m,
                    "score": (m["acc_start"] + m["acc_end"]) / 200 + m["f1"],
                    "segments": [r["segments"] for r in sel], "actions": sum(r["actions"] for r in sel)})
    return out


def gains_over(rows: list[dict], means: list[dict], base: str, key: tuple[str, ...]) -> list[dict]:
    """``means`` (:func:`mean_by` of ``rows`` over ``key`` + ``("mode",)``) with ``gain``: each one's score
    less that of the mode ``base`` of the same ``key``, and ``gains``: how many of its episodes gain, and
    lose, more than 0.001 against theirs."""
    score: dict = {}
    for r in rows:
        episode = tuple(r[f] for f in key) + (r["group"], r["speed"])
        score.setdefault(episode, {})[r["mode"]] = (r["acc_start"] + r["acc_end"]) / 200 + r["f1"]
    first = {tuple(m[f] for f in key): m["score"] for m in means if m["mode"] == base}
    for m in means:
        at = tuple(m[f] for f in key)
        m["gain"] = m["score"] - first[at]
        d = [v[m["mode"]] - v[base] for k, v in score.items() if k[:len(key)] == at]
        m["gains"] = (sum(x > 0.001 for x in d), sum(x < -0.001 for x in d))
    return means


def per_episode_lines(rows: list[dict], heads: tuple[str, ...], lead) -> list[str]:
    """The per-episode table under a report's summary: the columns ``heads`` (cells ``lead(row)``), then
    group, speed, start %, end %, F1 and segments."""
    lines = ["", "Score: (start % + end %)/200 + F1, the calibration's. Per episode:", "",
             "| " + " | ".join(heads) + " | group | speed | start % | end % | F1 | segments |",
             "|---" * (len(heads) + 6) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(lead(r)) + f" | {r['group']} | {r['speed']:g} | {r['acc_start']:.2f} | "
                     f"{r['acc_end']:.2f} | {r['f1']:.3f} | {r['segments']} |")
    return lines


def paired(rows: list[dict], base, other, same: tuple[str, ...]) -> list[tuple[dict, dict]]:
    """Each row for which ``base(row)`` holds, in order, with the row for which ``other`` holds that has
    the same values of the fields ``same`` (a report's per-row "before → after" table)."""
    return [(r, next(x for x in rows if other(x) and all(x[k] == r[k] for k in same))) for r in rows if base(r)]


#: The text columns of an encoded-files report's CSV (lossy_copies, variable_rate).
ENCODED_TEXTS = ("set", "encoder", "writer", "pace", "mode", "group")


def read_encoded_rows(path: Path, counts: tuple[str, ...]) -> list[dict]:
    """The rows of an encoded-files report's CSV, typed as its ``evaluate`` makes them: the columns
    :data:`ENCODED_TEXTS` as strings, ``counts`` and the segment and action counts as ints."""
    from selfimitate_jax.io import read_rows_csv

    return read_rows_csv(path, texts=ENCODED_TEXTS, ints=(*counts, "segments", "actions"))


def write_encoded_report(md_path: Path, lines: list[str], rows: list[dict], notes: str) -> None:
    """An encoded-files report at ``md_path``: ``lines`` (its title, text and summary), the per-episode
    table of ``rows`` (an episode × encoder × camera × mode each), then ``notes``."""
    from selfimitate_jax.io import write_text

    lines = lines + per_episode_lines(rows, ("episodes", "encoder", "camera", "mode"),
                                      lambda r: (r["set"], r["encoder"], r["pace"], r["mode"]))
    write_text(md_path, "\n".join(lines) + "\n" + notes)


def run_encoded(args, report) -> list[Path]:
    """``run`` of a report over episodes × cameras × encoders (lossy_copies, variable_rate: ``report`` is
    the module, with ``NAME``, ``PACES``, ``episodes``, ``evaluate`` and ``write``): every episode and
    camera, or with ``--quick`` Table 3's fixed 4.0 rad/s episode and the second camera, its ffmpeg
    rows written by the ffmpeg :func:`selfimitate_jax.reproductions.codecs.find_ffmpeg` finds."""
    from selfimitate_jax.reproductions.codecs import find_ffmpeg

    quick = bool(getattr(args, "quick", False))
    todo = report.episodes(heldout=False, speeds=(4.0,), groups=("fixed",)) if quick else report.episodes()
    rows = report.evaluate(todo, paces=report.PACES[1:2] if quick else report.PACES, ffmpeg=find_ffmpeg())
    command = f"selfimitate reproduce {report.NAME}" + (" --quick" if quick else "")
    return report.write(rows, Path(args.out), command)
