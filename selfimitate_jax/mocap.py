"""Real human motion: the CMU exercise motion capture ("mocap6") and how segmentations of it are scored.

The data (``shared/data/mocap6``, see its README): CMU Graphics Lab subjects 13 and 14 as prepared for
the BP-AR-HMM experiments (Fox et al., NIPS 2009; Hughes et al., NIPS 2012): ``<seq>.dat`` is ``T × 12``
joint angles at 10 frames/s (degrees; ``root.ty`` in CMU length units), each channel zero-mean;
``truelabels/<seq>.txt`` one 1-based label a frame into ``BehaviorNames.txt`` (12 exercises).

Where it is found: ``$SELFIMITATE_MOCAP6`` if set, else ``<project>/../shared/data/mocap6``
(:func:`data_dir`); the CLI's ``--data`` overrides both.

Scores (all NumPy; labels are any integers, one a frame):

- :func:`hamming`: the normalised Hamming distance after the best one-to-one matching of predicted to
  true labels (Hungarian, :func:`scipy.optimize.linear_sum_assignment` on the confusion matrix,
  maximising agreement). Predicted labels left unmatched (more predicted than true labels) and true labels
  left unmatched count as errors on every one of their frames. This is the yardstick of the BP-AR-HMM
  papers (there computed jointly over all sequences, one matching for all of them:
  :func:`hamming` on the concatenated labels does exactly that).
- :func:`boundary_f1`: change points of a label sequence are the frames ``t ≥ 1`` where the label
  differs from frame ``t − 1``; true and predicted change points are matched one-to-one within
  ``margin`` frames (default 1 = 0.1 s at 10 fps) with :func:`selfimitate_jax.metrics.match_points`.
- Peers on the same streams (:func:`hmm_labels`, :func:`bic_hmm_labels`, :func:`kernel_cpd_labels`):
  Gaussian HMMs fitted with hmmlearn (fixed K, or K chosen by BIC) and ruptures' KernelCPD.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from selfimitate_jax.errors import InputError

ENV_VAR = "SELFIMITATE_MOCAP6"
FPS = 10.0
CHANNELS = ("root.ty", "lowerback.rx", "lowerback.ry", "upperneck.ry", "rhumerus.rz", "rradius.rx",
            "lhumerus.rz", "lradius.rx", "rtibia.rx", "rfoot.rx", "ltibia.rx", "lfoot.rx")
UNITS = ("cmu_length",) + ("deg",) * 11
NUM_BEHAVIORS = 12


def data_dir(override: str | os.PathLike | None = None, *, must_exist: bool = True) -> Path:
    """The mocap6 folder: ``override``, else ``$SELFIMITATE_MOCAP6``, else ``<project>/../shared/data/mocap6``."""
    from selfimitate_jax.runtime import project_root

    if override is not None:
        path, why = Path(override), "--data"
    elif os.environ.get(ENV_VAR):
        path, why = Path(os.environ[ENV_VAR]), f"${ENV_VAR}"
    else:
        path, why = project_root().parent / "shared" / "data" / "mocap6", "the default location"
    if must_exist and not (path / "BehaviorNames.txt").is_file():
        raise InputError(f"no mocap6 data at {path} ({why}): expected BehaviorNames.txt, <seq>.dat and "
                         f"truelabels/<seq>.txt there; set --data or ${ENV_VAR}")
    return path


def layout_metadata(path: Path, num_channels: int) -> dict | None:
    """Metadata of a ``.dat`` file in a mocap6 folder (its rate, channels and units are in the README,
    not in the file); ``None`` for any other file."""
    path = Path(path)
    if (path.suffix.lower() == ".dat" and num_channels == len(CHANNELS)
            and (path.parent / "BehaviorNames.txt").is_file()
            and (path.parent / "truelabels").is_dir()):
        return {"fps": FPS, "channel_names": list(CHANNELS), "units": list(UNITS)}
    return None


def behavior_names(folder: Path) -> tuple[str, ...]:
    names = tuple(n.strip() for n in (Path(folder) / "BehaviorNames.txt").read_text().splitlines() if n.strip())
    if not names:
        raise InputError(f"{folder}/BehaviorNames.txt lists no behaviours")
    return names


def sequence_names(folder: Path) -> list[str]:
    """Sequences that have both ``<seq>.dat`` and ``truelabels/<seq>.txt``, sorted."""
    folder = Path(folder)
    names = sorted(p.stem for p in folder.glob("*.dat") if (folder / "truelabels" / f"{p.stem}.txt").is_file())
    if not names:
        raise InputError(f"no sequences in {folder}: expected <seq>.dat with truelabels/<seq>.txt")
    return names


@dataclasses.dataclass(frozen=True)
class Sequence_:
    """One labelled recording: the stream and its per-frame true labels (0-based behaviour index)."""

    name: str
    stream: "object"  # streams.Stream
    labels: np.ndarray  # (T,) int64, 0-based into behavior_names
    behavior_names: tuple[str, ...]


def load_sequence(folder: Path, name: str) -> Sequence_:
    """Read ``<name>.dat`` and ``truelabels/<name>.txt``; lengths and label range are checked."""
    from selfimitate_jax.streams import load_stream

    folder = Path(folder)
    names = behavior_names(folder)
    stream = load_stream(folder / f"{name}.dat", fps=FPS, channel_names=CHANNELS, units=UNITS)
    lab_path = folder / "truelabels" / f"{name}.txt"
    if not lab_path.is_file():
        raise InputError(f"no labels for {name}: {lab_path} does not exist")
    try:
        raw = np.asarray([int(v) for v in lab_path.read_text().split()], np.int64)
    except ValueError as err:
        raise InputError(f"{lab_path}: labels must be integers ({err})") from None
    if len(raw) != stream.num_frames:
        raise InputError(f"{lab_path} has {len(raw)} labels for {stream.num_frames} frames of {name}.dat")
    if raw.min() < 1 or raw.max() > len(names):
        raise InputError(f"{lab_path}: labels must lie in 1..{len(names)} (BehaviorNames.txt), "
                         f"got range {raw.min()}..{raw.max()}")
    return Sequence_(name=name, stream=stream, labels=raw - 1, behavior_names=names)


# ----------------------------------------------------------------------------------------- scoring
def _check_pair(true, pred) -> tuple[np.ndarray, np.ndarray]:
    true = np.asarray(true)
    pred = np.asarray(pred)
    if true.ndim != 1 or pred.shape != true.shape:
        raise InputError(f"label sequences must be 1-D of one length, got {true.shape} and {pred.shape}")
    if len(true) == 0:
        raise InputError("label sequences are empty")
    for what, arr in (("true", true), ("predicted", pred)):
        if not np.issubdtype(arr.dtype, np.integer):
            raise InputError(f"{what} labels must be integers, got dtype {arr.dtype}")
    return true.astype(np.int64), pred.astype(np.int64)


@dataclasses.dataclass(frozen=True)
class HammingResult:
    distance: float  # errors / T after the best one-to-one matching
    errors: int
    mapping: dict  # predicted label -> matched true label (unmatched predicted labels absent)
    num_true_labels: int
    num_pred_labels: int


def hamming(true, pred) -> HammingResult:
    """Normalised Hamming distance after the best one-to-one label matching (Hungarian).

    ``1 − max_σ Σ_t [σ(pred_t) = true_t] / T`` over one-to-one maps σ from predicted to true labels; a
    predicted label with no partner (when there are more predicted than true labels) is wrong on all of
    its frames.
    """
    from scipy.optimize import linear_sum_assignment

    true, pred = _check_pair(true, pred)
    t_vals, t_idx = np.unique(true, return_inverse=True)
    p_vals, p_idx = np.unique(pred, return_inverse=True)
    conf = np.zeros((len(p_vals), len(t_vals)), np.int64)
    np.add.at(conf, (p_idx, t_idx), 1)
    rows, cols = linear_sum_assignment(conf, maximize=True)
    agree = int(conf[rows, cols].sum())
    errors = len(true) - agree
    mapping = {int(p_vals[r]): int(t_vals[c]) for r, c in zip(rows, cols)}
    return HammingResult(distance=errors / len(true), errors=errors, mapping=mapping,
                         num_true_labels=len(t_vals), num_pred_labels=len(p_vals))


def label_change_points(labels) -> np.ndarray:
    """Frames ``t ≥ 1`` whose label differs from frame ``t − 1``."""
    labels = np.asarray(labels)
    return np.nonzero(labels[1:] != labels[:-1])[0] + 1


@dataclasses.dataclass(frozen=True)
class BoundaryResult:
    f1: float
    precision: float
    recall: float
    hits: int
    num_true: int
    num_pred: int


def boundary_f1(true, pred, margin: int = 1) -> BoundaryResult:
    """F1 of the predicted label changes against the true ones, matched one-to-one within ``margin``."""
    from selfimitate_jax.metrics import match_points

    true, pred = _check_pair(true, pred)
    if margin < 0:
        raise InputError(f"margin must be >= 0, got {margin}")
    cp_t, cp_p = label_change_points(true), label_change_points(pred)
    hits = match_points(cp_p, cp_t, margin)
    precision = hits / len(cp_p) if len(cp_p) else (1.0 if len(cp_t) == 0 else 0.0)
    recall = hits / len(cp_t) if len(cp_t) else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return BoundaryResult(f1=float(f1), precision=float(precision), recall=float(recall), hits=int(hits),
                          num_true=len(cp_t), num_pred=len(cp_p))


def segments_to_labels(num_frames: int, bounds: Sequence[tuple[int, int]], seg_labels: Sequence[int],
                       fill: int = -1) -> np.ndarray:
    """Per-frame labels from inclusive ``[start, end]`` segments and one label each; other frames ``fill``."""
    out = np.full(int(num_frames), int(fill), np.int64)
    if len(bounds) != len(seg_labels):
        raise InputError(f"{len(bounds)} segments but {len(seg_labels)} labels")
    for (s, e), lab in zip(bounds, seg_labels):
        if not 0 <= s <= e < num_frames:
            raise InputError(f"segment [{s}, {e}] is outside frames 0..{num_frames - 1}")
        out[s:e + 1] = int(lab)
    return out


# ------------------------------------------------------------------------------------------- peers
def standardize(x: np.ndarray) -> np.ndarray:
    """Each channel to zero mean and unit variance over the sequence (the peers are batch methods)."""
    x = np.asarray(x, np.float64)
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def _fit_hmm(xs: Sequence[np.ndarray], k: int, seed: int, n_iter: int):
    from hmmlearn import hmm

    model = hmm.GaussianHMM(n_components=int(k), covariance_type="diag", n_iter=int(n_iter),
                            random_state=int(seed), min_covar=1e-3, tol=1e-3)
    x = np.concatenate(xs, axis=0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # hmmlearn warns on non-monotone EM steps of degenerate states
        model.fit(x, lengths=[len(a) for a in xs])
    return model, x


def hmm_labels(xs: Sequence[np.ndarray], k: int, *, seed: int = 0, n_iter: int = 100,
               restarts: int = 3) -> tuple[list[np.ndarray], dict]:
    """Viterbi labels of a K-state diagonal-Gaussian HMM fitted jointly to the sequences ``xs``
    (best log-likelihood of ``restarts`` seeded EM runs). Returns per-sequence labels and a summary."""
    best = None
    failed = 0
    for r in range(int(restarts)):
        try:
            model, x = _fit_hmm(xs, k, seed + r, n_iter)
            ll = float(model.score(x, lengths=[len(a) for a in xs]))
        except ValueError:  # EM collapsed (e.g. NaN start probabilities): counted, not hidden
            failed += 1
            continue
        if not math.isfinite(ll):
            failed += 1
            continue
        if best is None or ll > best[1]:
            best = (model, ll)
    if best is None:
        raise InputError(f"every one of {restarts} EM runs of the K={k} HMM failed")
    model, ll = best
    labels = [model.predict(a) for a in xs]
    return labels, {"k": int(k), "loglik": ll, "failed_restarts": failed,
                    "bic": float(model.bic(np.concatenate(xs), lengths=[len(a) for a in xs]))}


def bic_hmm_labels(xs: Sequence[np.ndarray], ks: Sequence[int], *, seed: int = 0, n_iter: int = 100,
                   restarts: int = 3) -> tuple[list[np.ndarray], dict]:
    """:func:`hmm_labels` with K chosen from ``ks`` by the lowest BIC (hmmlearn's parameter count)."""
    fits = []
    for k in ks:
        try:
            fits.append(hmm_labels(xs, k, seed=seed, n_iter=n_iter, restarts=restarts))
        except InputError:
            fits.append(None)  # every run of this K failed; reported in bic_by_k as nan
    ok = [f for f in fits if f is not None]
    if not ok:
        raise InputError(f"every HMM fit failed for K in {list(ks)}")
    labels, info = min(ok, key=lambda f: f[1]["bic"])
    return labels, {**info, "bic_by_k": {int(k): (f[1]["bic"] if f else float("nan"))
                                         for k, f in zip(ks, fits)},
                    "failed_restarts_by_k": {int(k): (f[1]["failed_restarts"] if f else restarts)
                                             for k, f in zip(ks, fits)}}


def kernel_cpd_labels(x: np.ndarray, *, penalty: float | None = None, n_bkps: int | None = None,
                      min_size: int = 2) -> tuple[np.ndarray, list[int]]:
    """ruptures KernelCPD (RBF kernel, median-heuristic width) on one standardised sequence; every
    segment gets its own label. Exactly one of ``penalty`` (per change point) and ``n_bkps``."""
    import ruptures as rpt

    if (penalty is None) == (n_bkps is None):
        raise InputError("kernel_cpd_labels needs exactly one of penalty and n_bkps")
    algo = rpt.KernelCPD(kernel="rbf", min_size=int(min_size)).fit(np.asarray(x, np.float64))
    bkps = algo.predict(pen=float(penalty)) if penalty is not None else algo.predict(n_bkps=int(n_bkps))
    labels = np.zeros(len(x), np.int64)
    for i, b in enumerate(bkps[:-1]):
        labels[b:] = i + 1
    return labels, [int(b) for b in bkps[:-1]]


def bic_penalty(num_frames: int) -> float:
    """The stated KernelCPD penalty per change point: ``log T`` (BIC's cost of one more parameter, in
    the units of the RBF kernel cost, whose per-frame value lies in [0, 1]). One formula for every
    sequence, never tuned per sequence."""
    if num_frames < 2:
        raise InputError(f"bic_penalty needs at least 2 frames, got {num_frames}")
    return math.log(num_frames)


CMU_LENGTH_M = 0.0254 / 0.45  # CMU ASF files declare `length 0.45`: one unit is 1/0.45 inch


def to_si(stream):
    """Degrees and servo steps to radians and CMU length units to metres (what TGAR-HMM's γ, in rad²,
    expects)."""
    stream = stream.to_radians()
    data = stream.data.astype(np.float64)
    units = list(stream.units)
    for i, u in enumerate(units):
        if u == "cmu_length":
            data[:, i] *= CMU_LENGTH_M
            units[i] = "m"
    return dataclasses.replace(stream, data=data.astype(np.float32), units=tuple(units))


def from_si(data, units) -> np.ndarray:
    """The inverse of :func:`to_si`: ``(T, C)`` values in SI units back to the channels' own ``units`` (as
    recorded: radians to degrees or servo steps, metres to CMU lengths, others as they are), float64. A
    full-turn servo's angle past ±180° is written as its register reads it (4096 steps on: 0 … 4095)."""
    from selfimitate_jax.stream_units import _DEG_UNITS, full_turn, servo_unit

    data = np.array(data, np.float64)
    if data.ndim != 2 or data.shape[1] != len(units):
        raise InputError(f"from_si needs (T, {len(units)}) data for units {list(units)}, got shape {data.shape}")
    for i, u in enumerate(units):
        servo = servo_unit(u)
        if str(u).lower() in _DEG_UNITS:
            data[:, i] = np.rad2deg(data[:, i])
        elif servo is not None:  # to a hundredth of a step, on the register's turn (0 ≤ v < 4096) for an MX-28
            zero, step, _ = servo
            data[:, i] = np.round(data[:, i] / step + zero, 2)
            if (turn := full_turn(u)) is not None:
                data[:, i] = np.mod(data[:, i], turn)
        elif u == "cmu_length":
            data[:, i] /= CMU_LENGTH_M
    return data
