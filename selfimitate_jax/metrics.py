"""Segmentation metrics shared by every segmenter (Inc-KSFA, the baselines, the peers).

Definitions (DESIGN.md, where the paper is silent):

- Each true action ``i`` spans the inclusive frames ``[s_i, e_i]``, of length ``L_i = e_i - s_i + 1``.
- It is matched to at most one detected segment: the one that overlaps it most (ties: the earlier one);
  each detected segment is matched to at most one true action (greedy by overlap, largest first).
- Accuracy of a boundary ``b`` with matched estimate ``b̂`` is ``100 * max(0, 1 - |b̂ - b| / L_i)``; an
  unmatched action scores 0 on both boundaries (paper Tables 3-4 report these as percentages).
- Boundary F1: the boundaries are the change points ``{s_i} ∪ {e_i + 1}`` (the first frame of motion and
  the first still frame after it). True and detected change points are matched one-to-one, closest first,
  within ``margin`` frames; precision = matched / detected, recall = matched / true.
- Latency: for each matched true start, ``decided_at - s_i`` where ``decided_at`` is the frame at which
  the online segmenter had declared that start (``None`` when the segmenter does not report it).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from selfimitate_jax.errors import InputError


@dataclasses.dataclass(frozen=True)
class SegmentScores:
    """Scores of one segmentation against the ground truth (means over the true actions)."""

    acc_start: float  # %, mean over true actions
    acc_end: float  # %
    err_start: float  # frames, mean |ŝ - s| over matched actions (nan if none matched)
    err_end: float  # frames
    f1: float  # boundary F1 within ±margin frames
    precision: float
    recall: float
    latency: float  # frames, mean over matched starts with a decision time (nan if unknown)
    num_true: int
    num_pred: int
    per_action_acc_start: np.ndarray  # (A,) %
    per_action_acc_end: np.ndarray  # (A,) %
    per_action_err_start: np.ndarray  # (A,) frames, nan where unmatched
    per_action_err_end: np.ndarray  # (A,) frames, nan where unmatched
    matched: np.ndarray  # (A,) index of the matched detected segment, -1 if none

    def as_dict(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def check_ground_truth(starts, ends, labels, num_frames: int, source) -> tuple[np.ndarray, np.ndarray, list | None]:
    """Validate a file's ground truth: ``(starts, ends, labels)`` as int64 arrays and a list (or None).

    ``starts`` and ``ends`` must be 1-D, integral, of one length (``labels`` too, when given), each
    action ``0 ≤ s ≤ e < num_frames``, in order and not overlapping (``s_{i+1} ≥ e_i``: a fluid
    boundary frame may be shared). Anything else is an :class:`InputError` naming ``source`` and the
    first bad action, so no score is ever computed against truth that cannot be right.
    """
    out = []
    for name, arr in (("starts", starts), ("ends", ends)):
        a = np.asarray(arr)
        if a.ndim != 1 or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise InputError(f"{source}: '{name}' must be a 1-D array of frame indices, got {a.dtype} {a.shape}")
        if np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a) & (a == np.round(a))):
            raise InputError(f"{source}: '{name}' holds non-integer frame indices")
        out.append(a.astype(np.int64))
    s, e = out
    if len(s) != len(e):
        raise InputError(f"{source}: {len(s)} starts but {len(e)} ends")
    if labels is not None:
        labels = [str(x) for x in np.asarray(labels).reshape(-1)]
        if len(labels) != len(s):
            raise InputError(f"{source}: {len(labels)} labels for {len(s)} actions")
    for i in range(len(s)):
        if not 0 <= s[i] <= e[i] < num_frames:
            raise InputError(f"{source}: action {i} [{s[i]}, {e[i]}] is not within frames 0..{num_frames - 1} "
                             "with start ≤ end")
        if i and s[i] < e[i - 1]:
            raise InputError(f"{source}: action {i} starts at {s[i]}, before action {i - 1} ends ({e[i - 1]})")
    return s, e, labels


def _as_segments(segments) -> np.ndarray:
    raw = np.asarray(segments, dtype=np.float64).reshape(-1, 2) if len(segments) else np.zeros((0, 2))
    whole = (np.isfinite(raw) & (raw == np.round(raw))).all(axis=1)
    if not np.all(whole):
        bad = raw[~whole][0]
        raise InputError(f"segment [{bad[0]:g}, {bad[1]:g}] is not two whole frame indices")
    arr = raw.astype(np.int64)
    if np.any(arr[:, 1] < arr[:, 0]):
        bad = arr[arr[:, 1] < arr[:, 0]][0]
        raise InputError(f"segment [{bad[0]}, {bad[1]}] ends before it starts")
    return arr


def match_segments(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """For each true segment, the index of its matched predicted segment (-1 if none), one-to-one.

    Greedy on overlap (in frames), largest overlap first; only overlapping pairs are matched.
    """
    num_true, num_pred = len(true), len(pred)
    matched = -np.ones(num_true, dtype=np.int64)
    if num_true == 0 or num_pred == 0:
        return matched
    lo = np.maximum(true[:, None, 0], pred[None, :, 0])
    hi = np.minimum(true[:, None, 1], pred[None, :, 1])
    overlap = np.clip(hi - lo + 1, 0, None)
    used = np.zeros(num_pred, dtype=bool)
    # Largest overlap first; ties broken by the earlier true action, then the earlier prediction.
    order = sorted(((-overlap[i, j], i, j) for i in range(num_true) for j in range(num_pred) if overlap[i, j] > 0))
    for _, i, j in order:
        if matched[i] < 0 and not used[j]:
            matched[i] = j
            used[j] = True
    return matched


def match_points(pred: Sequence[int], true: Sequence[int], margin: int) -> int:
    """Number of true change points matched one-to-one to a prediction within ``margin`` frames.

    Pairs are taken closest first, so the count is the maximum matching whenever points of one kind are
    more than ``2 * margin`` apart (always the case for boundaries of actions longer than the margin).
    """
    pred = np.asarray(pred, dtype=np.int64)
    true = np.asarray(true, dtype=np.int64)
    if len(pred) == 0 or len(true) == 0:
        return 0
    dist = np.abs(true[:, None] - pred[None, :])
    pairs = sorted((dist[i, j], i, j) for i, j in zip(*np.nonzero(dist <= margin)))
    used_t, used_p, count = set(), set(), 0
    for _, i, j in pairs:
        if i not in used_t and j not in used_p:
            used_t.add(i)
            used_p.add(j)
            count += 1
    return count


def change_points(segments: np.ndarray) -> np.ndarray:
    """Change points of inclusive segments: each start and the frame after each end, sorted, unique."""
    if len(segments) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.unique(np.concatenate([segments[:, 0], segments[:, 1] + 1]))


def score_segments(pred_segments, true_starts, true_ends, *, margin: int = 3,
                   decided_at: Sequence[int] | None = None) -> SegmentScores:
    """Score detected segments against the true actions (see the module docstring).

    Args:
      pred_segments: detected ``[[start, end], ...]`` inclusive frame indices.
      true_starts, true_ends: (A,) inclusive frame indices of each true action.
      margin: boundary F1 tolerance in frames.
      decided_at: for each detected segment, the frame at which its start was declared online.
    """
    if margin < 0:
        raise InputError(f"margin must be >= 0, got {margin}")
    pred = _as_segments(pred_segments)
    true = _as_segments(np.stack([np.asarray(true_starts), np.asarray(true_ends)], axis=-1)
                        if len(true_starts) else [])
    if decided_at is not None and len(decided_at) != len(pred):
        raise InputError(f"decided_at has {len(decided_at)} entries for {len(pred)} segments")
    matched = match_segments(pred, true)
    lengths = (true[:, 1] - true[:, 0] + 1).astype(np.float64)
    err_s = np.full(len(true), np.nan)
    err_e = np.full(len(true), np.nan)
    ok = matched >= 0
    err_s[ok] = np.abs(pred[matched[ok], 0] - true[ok, 0])
    err_e[ok] = np.abs(pred[matched[ok], 1] - true[ok, 1])
    acc_s = np.where(ok, 100.0 * np.maximum(0.0, 1.0 - np.nan_to_num(err_s) / lengths), 0.0)
    acc_e = np.where(ok, 100.0 * np.maximum(0.0, 1.0 - np.nan_to_num(err_e) / lengths), 0.0)

    cp_true, cp_pred = change_points(true), change_points(pred)
    hits = match_points(cp_pred, cp_true, margin)
    precision = hits / len(cp_pred) if len(cp_pred) else (1.0 if len(cp_true) == 0 else 0.0)
    recall = hits / len(cp_true) if len(cp_true) else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0

    latency = float("nan")
    if decided_at is not None and ok.any():
        dec = np.asarray(decided_at, dtype=np.int64)
        latency = float(np.mean(dec[matched[ok]] - true[ok, 0]))

    def mean(x):
        return float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")

    return SegmentScores(
        acc_start=float(acc_s.mean()) if len(true) else float("nan"),
        acc_end=float(acc_e.mean()) if len(true) else float("nan"),
        err_start=mean(err_s), err_end=mean(err_e), f1=float(f1), precision=float(precision),
        recall=float(recall), latency=latency, num_true=len(true), num_pred=len(pred),
        per_action_acc_start=acc_s, per_action_acc_end=acc_e, per_action_err_start=err_s,
        per_action_err_end=err_e, matched=matched)
