"""Stage 1: how the one Inc-KSFA setting of Table 3 was chosen, and how it holds on unseen episodes.

Calibration: the 2.5 rad/s episodes of both groups, each with three draws of the sensor noise (σ =
0.01, seeds ``CAL_SEEDS``: one draw alone was overfitted, see there). For each Inc-KSFA setting of a
small grid (RBF width σ × admission coherence × number of slow features J × whitening rank r × lag
of the temporal difference, J ≤ r), ζ is computed once per episode; then every point of a decision grid
(τ, hysteresis, noise gate, onset gate, min duration, min gap, ζ smoothing, join gap) is one row of one
vmapped ``boundaries.detect``. The score is
mean (start + end accuracy) / 200 + F1@±3 (DESIGN.md's metrics), averaged over the six series; the
best point over both grids became the Inc-KSFA defaults (``ksfa.default_config/default_params``) and
stage 1's decision point (:data:`STAGE1_DECISION`), chosen once: a re-run keeps them unless its best
point beats them by more than ``REOPEN_MARGIN`` on the calibration series, and, since stage 3 added the
reversal cue to the package's rule, by more than that with the cue too (:func:`choose`, :func:`reopens`;
the report then names both). Every start of this grid is where its trace-back ends; stage 2
(``start_calibration``) chose the package's decision rule (``boundaries.default_params``) from stage
1's point with a start lead and a wider onset gate, on the same series and held-out sets; stage 3
(``reversal_calibration``) then chose the reversal cue's threshold on top. Stages 1 and 2 came before
the cue: their decision points leave it off (reversal −1) unless they name it (:data:`BEFORE_CUE`,
:func:`stage_point`).

Held out (never used to choose): the 1.0 and 4.0 rad/s episodes (seed 0), all six with another noise
seed (1), six shuffled episodes at speeds no issue names (1.5, 2.0, 3.0 rad/s, seed 1), and four
shuffled ones at 1.75 and 3.25 rad/s with more sensor noise (σ 0.015, seed 2). Each set, and the
calibration episodes, is scored with the chosen setting and with the previous release's values (σ 0.025,
admit 0.9, J 16, rank 32, lag 2; τ 0.1, hysteresis 0.3, noise gate 1.5, onset gate 1, min duration 6,
min gap 1, no smoothing, join gap 16, joined boundary at the frame of least ζ).

Writes results/segmentation_calibration.csv (every Inc-KSFA setting with its best decision point) and
results/segmentation_calibration.md. About 85 minutes on 2 CPU cores (the episodes are cached; measured
with other jobs sharing the cores).
"""

from __future__ import annotations

import csv
import functools
import itertools
from pathlib import Path

import numpy as np

NAME = "segmentation_calibration"
HELP = "how the Inc-KSFA/boundary defaults were chosen (2.5 rad/s) and their held-out scores"

NOISE = 0.01
# Noise draws of the calibration episodes: with one draw (seed 0 alone) a 7,776-point decision grid chose
# a point that scored worse than the previous release on all three held-out sets (it fitted that draw:
# on draws 1 and 2 of the same episodes it lost 0.03-0.10 of score to the runner-up); 3 and 4 keep seed
# 1 free for the held-out "all six" set. Noise is added to the cached clean episodes: no new simulation.
CAL_SEEDS = (0, 3, 4)
# lag k: δ compares frames k apart (``KSFAConfig.lag``); for a slow motion it raises the motion-to-noise
# ratio of δ by about k², and the decision rule is re-chosen with it (a lag-3 difference tried alone,
# with lag 1's rule, had merged adjacent fluid actions).
# rank r (the whitening's truncation) and J (slow features in δ) were 32 and (8, 16) in earlier grids;
# with them the middle phases of the kicks (leg lifted toward the camera: 1-3x the noise in the lag-2
# frame difference, as visible as RRAF90) stayed under the low level, and kick starts scored 12-26 %.
# Tried with the defaults' decision rule on the seed-0 episodes (start / end / F1 at 2.5 rad/s; 1.0+4.0):
# J 16 r 32 89.1 / 96.7 / 0.891 (87.9 / 92.7 / 0.795); J 32 r 48 95.3 / 91.9 / 0.898 (88.5 / 93.3 / 0.808);
# J 48 r 64 91.1 / 95.4 / 0.885 (90.8 / 92.8 / 0.809). σ 0.04, admit 0.8, J 8 and lag 1 were dropped: in
# the 36-setting grid before (mujoco 4.1.0) no setting using them ranked first or second.
KSFA_GRID = dict(sigma=(0.025, 0.03), admit=(0.9,), num_slow=(16, 32, 48), rank=(32, 48, 64), lag=(2, 3))
KSFA_INT = ("num_slow", "rank", "lag")

# join_at_min is the rule, not an axis: before this grid, with the previous release's other values,
# join_at_min True scored higher than False at every join gap tried (2-12 frames) on the seed-0
# calibration episodes.
# τ 0.05, onset gate 0.75 and min duration 8 were dropped after the single-draw calibration, where no
# Inc-KSFA setting's best point used them but one (ranked 9th of 12).
# The lag-2 choice sits on the grid's lowest τ (0.1): with τ 0.05 / 0.075, min duration 8 and join gap 20
# added for that setting alone, the best point stayed τ 0.1 (0.075 scored 1.8321, join gap 20 1.8339).
# A relative low level was tried and dropped (mujoco 4.1.0 episodes, Inc-KSFA J 16 rank 32 lag 2, τ 0.1,
# noise gate 1.5, onset 1, min duration 6, smooth 1, × hysteresis 0.3/0.5 × min gap 1/2 × join gap 8/16):
# inside an action ζ also counted as low below dip × the action's peak ζ, meant for the brief overhead
# reversals merged at 4.0 rad/s. Every dip > 0 scored lower than dip 0 at every point (dip 0: 1.8238;
# dip 0.001 of the action's max ζ 1.7853, 0.01 1.7164; of its geometric running mean: 0.005 1.8210, 0.05
# 1.7671): the splits it adds at 2.5 rad/s cost more F1 than any boundary it finds.
# The rank-48 / J 32 choice sits on the low edge of six axes (τ, hysteresis, noise gate, onset gate, min
# gap, smoothing). Beyond them, for that Inc-KSFA setting alone (τ 0.05/0.1/0.2 × hysteresis 0.1/0.2/0.3/
# 0.5 × noise gate 1.0/1.5/2.0 × onset gate 0.7/1.0/1.5 × min duration 4/6 × min gap 1/2 × smoothing 1/2 ×
# join gap 8/12/16, 2,592 points, QR SVD): the best point was τ 0.05, hysteresis 0.5 (the same low level
# as 0.1 × 0.3 within 0.005), noise gate 1.0, at 1.8512 against the defaults' 1.8453, less than
# REOPEN_MARGIN, so the defaults stay; the best with hysteresis 0.1 / 0.2 scored 1.8364 / 1.8366, with
# onset gate 0.7 1.8429.
DECISION_GRID = dict(tau=(0.1, 0.2, 0.3), hysteresis=(0.3, 0.5, 0.7), noise_gate=(1.5, 2.0, 4.0),
                     onset_gate=(1.0, 1.5), min_duration=(4, 6), min_gap=(1, 2, 4),
                     smooth=(1, 2), join_gap=(4, 8, 12, 16), join_at_min=(True,))
PREVIOUS = dict(ksfa=dict(sigma=0.025, admit=0.9, num_slow=16, rank=32, lag=2),
                decision=dict(tau=0.1, hysteresis=0.3, noise_gate=1.5, onset_gate=1.0, min_duration=6,
                              min_gap=1, smooth=1, join_gap=16, join_at_min=True, start_lead=0))
#: This grid's choice of decision point, for the package's Inc-KSFA setting (its row in
#: results/segmentation_calibration.csv). Every start sits where its trace-back ends (start lead 0);
#: stage 2 (``start_calibration``) chose the package's decision rule from here, with the start lead.
STAGE1_DECISION = dict(tau=0.1, hysteresis=0.3, noise_gate=1.5, onset_gate=1.0, min_duration=6, min_gap=1,
                       smooth=1, join_gap=12, join_at_min=True, start_lead=0)
#: What stages 1 and 2 (this grid and ``start_calibration``) decide with beyond their points' values: the
#: rule as it was before stage 3 (``reversal_calibration``) added the reversal cue, off. So their grids,
#: CSVs and held-out scores stay what they were when they chose, and need no motion cue.
BEFORE_CUE = dict(reversal=-1.0)
CHUNK = 1024  # decision points per vmapped call
# The defaults are chosen once: a re-run reopens the choice only if a setting beats the package defaults
# on the calibration series by more than this. The same defaults scored 1.8362 there with mujoco 4.0.1 on
# one machine and 1.8238 with 4.1.0 on another (README, "Across machines"), and the best lag-3 point
# 1.8346 and 1.8272: re-runs move scores by about 0.01, and the ranking of the top two flipped with them.
# On that 4.1.0 re-run the grid's best (lag 3, τ 0.2, smoothing 2, join gap 12; +0.0034) scored below the
# defaults on all four held-out sets (−0.003 to −0.050), and they were kept. The grid with the rank axis
# then reopened the choice: J 32, rank 48 (join gap 12) scored 1.8453, +0.0215 over those defaults (J 16,
# rank 32), and became the defaults; held out it scored +0.019, −0.002, −0.032, +0.029 against them, and
# +0.018, −0.002, −0.038, +0.029 rescored after the CPU SVD moved to the QR algorithm (`ksfa._small_svd`;
# results/segmentation_calibration.md).
REOPEN_MARGIN = 0.01


def ksfa_settings(grid=None) -> list[dict]:
    """The Inc-KSFA settings of a grid (a product of its axes, J ≤ rank)."""
    grid = KSFA_GRID if grid is None else grid
    settings = [dict(zip(grid, v)) for v in itertools.product(*grid.values())]
    return [s for s in settings if s["num_slow"] <= s["rank"]]


def calibration_specs(quick: bool = False):
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    if quick:  # a two-action episode (smoke tests), the one the sweep tests use
        return [EpisodeSpec(("RAR90", "RAL90"), 4.0, "fixed", noise=NOISE, seed=0)]
    return [EpisodeSpec(ACTION_LABELS, 2.5, g, noise=NOISE, seed=seed)
            for seed in CAL_SEEDS for g in ("fixed", "fluid")]


def heldout_sets():
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    groups = ("fixed", "fluid")
    return {
        "1.0 and 4.0 rad/s, seed 0": [EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=0)
                                      for g in groups for s in (1.0, 4.0)],
        "all six, noise seed 1": [EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=1)
                                  for g in groups for s in (1.0, 2.5, 4.0)],
        "shuffled, 1.5/2.0/3.0 rad/s, seed 1": [
            EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=1, shuffle=True)
            for g in groups for s in (1.5, 2.0, 3.0)],
        "shuffled, 1.75/3.25 rad/s, seed 2, noise 0.015": [
            EpisodeSpec(ACTION_LABELS, s, g, noise=0.015, seed=2, shuffle=True)
            for g in groups for s in (1.75, 3.25)],
    }


def zeta_series(specs, sigma, admit, num_slow, rank=32, lag=1, progress=False, turn=False, energy=False):
    """ζ of each episode with one Inc-KSFA setting (the CLI's chunked path), with its ground truth:
    ``(ζ, starts, ends)``, and with ``turn`` the frames' motion cue (``boundaries.motion_turn``) after
    them; with ``energy`` the cue and then the frames' motion energy (``boundaries.motion_energy``)."""
    import dataclasses

    from selfimitate_jax import ksfa
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.sim import simulate

    cfg = dataclasses.replace(ksfa.default_config(), num_slow=num_slow, rank=rank, lag=lag)
    base = ksfa.default_params()
    kp = ksfa.make_params(sigma=sigma, admit=admit, noise_floor=float(base.noise_floor),
                          forget=float(base.forget))
    out = []
    for spec in specs:
        ep = simulate(spec)
        r = segment_frames(ep.frames, cfg=cfg, kparams=kp, progress=progress)
        row = (np.asarray(r["zeta"]), np.asarray(ep.starts), np.asarray(ep.ends))
        if turn or energy:
            row += (np.asarray(r["turn"]),)
        if energy:
            row += (np.asarray(r["energy"]),)
        out.append(row)
    return out


def stage_point(point: dict) -> dict:
    """A decision point as stages 1 and 2 decide with it: :data:`BEFORE_CUE` unless it names the value."""
    return {**BEFORE_CUE, **point}


def segments(series, point: dict) -> list:
    """Segments of each ζ series (:func:`zeta_series`' rows) under one decision point (:func:`stage_point`),
    with the series' motion cue and energy where it has them: the segments :func:`score_grid` scores."""
    from selfimitate_jax import boundaries

    p = boundaries.make_params(**stage_point(point))
    return [boundaries.segment_series(z, p, cue[0] if cue else None, cue[1] if len(cue) > 1 else None)[0]
            for z, _, _, *cue in series]


def match_counts(series, point: dict, labels=None, kicks=()) -> dict:
    """Over the ζ series (:func:`zeta_series`' rows) at one decision point: ``missed`` (actions no segment
    is matched to), ``segments`` and true ``actions``; with ``labels`` (each series' action labels) also
    ``kick_start`` / ``kick_end``, the mean start and end accuracy (%) of the actions named in ``kicks``
    (NaN where there are none)."""
    from selfimitate_jax.metrics import score_segments

    out = dict(missed=0, segments=0, actions=0)
    kick = []
    for i, ((_, starts, ends, *_), segs) in enumerate(zip(series, segments(series, point))):
        sc = score_segments(segs, starts, ends, margin=3)
        out["missed"] += int(np.sum(np.asarray(sc.matched) < 0))
        out["segments"] += len(segs)
        out["actions"] += len(starts)
        if labels is not None:
            kick += [(sc.per_action_acc_start[j], sc.per_action_acc_end[j])
                     for j, a in enumerate(labels[i]) if a in kicks]
    if labels is not None:
        out["kick_start"], out["kick_end"] = (np.mean(kick, axis=0) if kick else (np.nan, np.nan))
    return out


def batched_params(points: list[dict]):
    """Decision points (dicts of ``boundaries.make_params`` values, all with the same keys) as one
    ``BoundaryParams`` with a leading axis of ``len(points)``; values not given are the package's, but for
    the reversal cue, off unless a point names it (:func:`stage_point`)."""
    from selfimitate_jax import boundaries

    points = [stage_point(p) for p in points]
    return boundaries.make_params(**{n: np.array([p[n] for p in points]) for n in points[0]})


def decision_points(grid=DECISION_GRID):
    """All points of the decision grid as one batched ``BoundaryParams`` (and the list of dicts)."""
    names = list(grid)
    points = [dict(zip(names, p)) for p in itertools.product(*grid.values())]
    return points, batched_params(points)


@functools.cache
def _detect_over_points():
    """``boundaries.detect`` vmapped over a batch of decision points, jitted once for every call."""
    import jax

    from selfimitate_jax import boundaries

    return jax.jit(jax.vmap(boundaries.detect, in_axes=(None, None, 0, None, None)))


def score_grid(series, params, num):
    """Mean (start %, end %, F1@±3) over the episodes for each of ``num`` batched decision points.
    ``series``: ``(ζ, starts, ends)`` or, for points with a reversal threshold, ``(ζ, starts, ends,
    turn)`` with the frames' motion cue (without it a point's reversal cannot act: refused), and for
    points with a bridge ``(ζ, starts, ends, turn, energy)`` (likewise)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries
    from selfimitate_jax.metrics import score_segments

    run = _detect_over_points()
    total = np.zeros((num, 3))
    for zeta, starts, ends, *cue in series:
        z, valid = jnp.asarray(zeta), jnp.ones(len(zeta), bool)
        if not cue and np.any(np.asarray(params.reversal) > -1):
            raise ValueError("decision points with a reversal threshold need series with the motion cue "
                             "(zeta_series(..., turn=True))")
        if len(cue) < 2 and np.any(np.asarray(params.bridge) > 0):
            raise ValueError("decision points with a bridge need series with the motion energy "
                             "(zeta_series(..., energy=True))")
        turn = jnp.asarray(cue[0], z.dtype) if cue else jnp.ones_like(z)
        energy = jnp.asarray(cue[1], z.dtype) if len(cue) > 1 else jnp.zeros_like(z)
        for c in range(0, num, CHUNK):
            info = run(z, valid, jax.tree.map(lambda a: a[c:c + CHUNK], params), turn, energy)
            is_start, is_end = np.asarray(info.is_start), np.asarray(info.is_end)
            for k in range(is_start.shape[0]):
                segs = boundaries.flags_to_segments(is_start[k], is_end[k])
                sc = score_segments(segs, starts, ends, margin=3)
                total[c + k] += (sc.acc_start, sc.acc_end, sc.f1)
    return total / len(series)


def objective(scores):
    scores = np.asarray(scores)
    return (scores[..., 0] + scores[..., 1]) / 200.0 + scores[..., 2]


def score_one(specs, ksfa_setting, decision):
    return score_grid(zeta_series(specs, **ksfa_setting), batched_params([decision]), 1)[0]


def package_defaults() -> dict:
    """The package's Inc-KSFA and decision defaults, as grid settings (``ksfa`` / ``decision`` dicts); the
    decision's values are those of stages 1 and 2's grids (the reversal threshold, stage 3's, is not one)."""
    from selfimitate_jax import boundaries, ksfa

    cfg, kp, bp = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    values = dict(sigma=float(kp.sigma), admit=float(kp.admit), num_slow=cfg.num_slow, rank=cfg.rank,
                  lag=cfg.lag)
    py = boundaries.to_python(bp)
    return dict(ksfa={k: values[k] for k in KSFA_GRID},
                decision={k: py[k] for k in (*DECISION_GRID, "start_lead")})


def with_cue(point: dict) -> dict:
    """A decision point as the package decides with it: with stage 3's reversal threshold."""
    from selfimitate_jax import boundaries

    return {**point, "reversal": boundaries.REVERSAL_THRESHOLD}


def reopens(gain: float, gain_with_cue: float) -> bool:
    """Whether a re-run's best replaces the package defaults: it must beat them on the calibration series
    by more than :data:`REOPEN_MARGIN` both as stages 1 and 2 score (reversal cue off, :data:`BEFORE_CUE`)
    and as the package decides (with stage 3's cue, :func:`with_cue`). A lead that the cue takes away is a
    merge the package already splits, not a better rule."""
    return gain > REOPEN_MARGIN and gain_with_cue > REOPEN_MARGIN


def choose(rows, defaults: dict, defaults_score: float, lead_with_cue=None) -> tuple[dict, dict, bool]:
    """``(chosen, best, kept)``: the package defaults stay unless the grid's best row beats their score on
    the calibration series by more than :data:`REOPEN_MARGIN` (then the best row is the choice) and, where
    ``lead_with_cue`` is given, by more than that with the package's reversal cue too (:func:`reopens`).
    ``lead_with_cue(best)`` returns the best's score less the defaults' with the cue; it is asked only
    once the lead without the cue is past the margin (it needs ζ of the best's Inc-KSFA setting)."""
    best_row = max(rows, key=lambda r: r["objective"])
    best = dict(ksfa={k: best_row[k] for k in KSFA_GRID},  # this grid's starts are at their trace-back
                decision={**{k: best_row[k] for k in DECISION_GRID}, "start_lead": best_row.get("start_lead", 0)})
    gain = float(best_row["objective"]) - defaults_score
    reopen = gain > REOPEN_MARGIN
    if reopen and lead_with_cue is not None:
        reopen = reopens(gain, float(lead_with_cue(best)))
    return (best if reopen else defaults), best, not reopen


def lead_with_cue(specs, defaults: dict, best: dict, d_series=None) -> float:
    """The score of ``best`` less that of ``defaults`` (``ksfa`` / ``decision`` settings) on ``specs`` as
    the package decides, with the reversal cue (:func:`with_cue`); ζ of each Inc-KSFA setting once
    (``d_series``: the defaults' :func:`zeta_series` of ``specs`` with ``turn=True``, where already made)."""
    def cued(setting, series):
        one = batched_params([with_cue(setting["decision"])])
        return float(objective(score_grid(series, one, 1)[0]))

    if d_series is None:
        d_series = zeta_series(specs, **defaults["ksfa"], turn=True)
    same_ksfa = same_setting({**best, "decision": {}}, {**defaults, "decision": {}})
    b_series = d_series if same_ksfa else zeta_series(specs, **best["ksfa"], turn=True)
    return cued(best, b_series) - cued(defaults, d_series)


def read_rows(path) -> list[dict]:
    """The rows of a written ``segmentation_calibration.csv``, with each column of its kind."""
    from selfimitate_jax import boundaries

    def kind(k, v):
        if k in boundaries.BOOL_FIELDS:
            return bool(int(v))
        if k in boundaries.INT_FIELDS or k in KSFA_INT:
            return int(v)
        return float(v)

    with open(path, newline="") as f:
        return [{k: kind(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def same_setting(a: dict, b: dict) -> bool:
    """Whether two settings (``ksfa`` / ``decision`` dicts) are one grid point (float32 round-off aside)."""
    return all(np.isclose(float(a[part][k]), float(b[part][k]), rtol=1e-6)
               for part in ("ksfa", "decision") for k in a[part])


def grid_rows(settings, cal, points, params) -> list[dict]:
    """For each Inc-KSFA setting its best decision point and scores on the calibration series."""
    from selfimitate_jax.io import progress

    rows = []
    with progress(total=len(settings), unit="setting", desc="calibration") as bar:
        for ks in settings:
            scores = score_grid(zeta_series(cal, **ks), params, len(points))
            obj = objective(scores)
            b = int(np.argmax(obj))
            rows.append(dict(**ks, **points[b], acc_start=scores[b, 0], acc_end=scores[b, 1],
                             f1=scores[b, 2], objective=obj[b]))
            bar.update(1)
    return rows


def run(args) -> list[Path]:
    out = Path(args.out)
    quick = bool(getattr(args, "quick", False))
    kgrid = {k: v[:1] for k, v in KSFA_GRID.items()} if quick else KSFA_GRID
    dgrid = {k: v[:2] for k, v in DECISION_GRID.items()} if quick else DECISION_GRID
    points, params = decision_points(dgrid)
    settings = ksfa_settings(kgrid)
    rows = grid_rows(settings, calibration_specs(quick), points, params)
    return report(rows, out, quick=quick, num_points=len(points))


def report(rows, out: Path, *, quick: bool, num_points: int) -> list[Path]:
    """Choose (:func:`choose`), score the choice on the held-out sets and write the CSV and the report."""
    from selfimitate_jax.io import atomic_path, write_text

    cal = calibration_specs(quick)
    # this grid's own choice: the package's Inc-KSFA setting with STAGE1_DECISION (the package's decision
    # rule is stage 2's, start_calibration, which starts from it)
    defaults = dict(ksfa=package_defaults()["ksfa"], decision=dict(STAGE1_DECISION))
    # ζ of the defaults' setting once, with the motion cue, for their score and for the cued lead below
    d_series = zeta_series(cal, **defaults["ksfa"], turn=True)
    defaults_cal = score_grid(d_series, batched_params([defaults["decision"]]), 1)[0]
    d_score = float(objective(defaults_cal))
    # the package decides with stage 3's reversal cue: a lead past the margin reopens the choice only if
    # it holds with the cue too (asked only then: it needs the best setting's ζ with the motion cue)
    cue_lead = []  # the best's lead with the cue, where choose asks for it

    def lead(b):
        cue_lead.append(lead_with_cue(cal, defaults, b, d_series))
        return cue_lead[-1]

    chosen, best, kept = choose(rows, defaults, d_score, lead)
    best_score = float(max(r["objective"] for r in rows))

    compared = [("chosen", chosen)]
    if not same_setting(best, chosen):
        compared.append(("grid's best", best))
    compared.append(("previous release", PREVIOUS))
    held = {}
    if not quick:
        sets = {"calibration episodes (2.5 rad/s, noise seeds " + ", ".join(map(str, CAL_SEEDS)) + ")": cal,
                **heldout_sets()}
        for name, specs in sets.items():
            held[name] = {label: (defaults_cal if s is defaults and specs is cal
                                  else score_one(specs, s["ksfa"], s["decision"]))
                          for label, s in compared}

    csv_path, md_path = out / "segmentation_calibration.csv", out / "segmentation_calibration.md"
    cols = [*KSFA_GRID, *DECISION_GRID, "acc_start", "acc_end", "f1", "objective"]
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in rows:
                w.writerow([f"{r[c]:.4f}" if isinstance(r[c], float) else int(r[c]) if isinstance(r[c], bool)
                            else r[c] for c in cols])
    command = "selfimitate reproduce segmentation_calibration" + (" --quick" if quick else "")
    lines = [
        "# Segmentation calibration — how the one setting was chosen",
        "",
        f"Command: `{command}`",
        "",
        ("Calibration episodes: 2.5 rad/s, fixed and fluid, " + (
            f"noise σ = {NOISE} drawn with seeds {', '.join(map(str, CAL_SEEDS))} (six series). "
            if not quick else f"noise σ = {NOISE}. ") +
         f"{len(rows)} Inc-KSFA settings × {num_points} decision points; score = "
         "(start % + end %)/200 + F1@±3, mean over the series. Best decision point per Inc-KSFA setting:"),
        "",
        "| σ | admit | J | rank | lag | τ | hyst. | noise gate | onset gate | min dur. | min gap | smooth | join "
        "| join at min ζ | start % | end % | F1 | score |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: -r["objective"]):
        lines.append("| " + " | ".join(f"{r[c]:g}" for c in [*KSFA_GRID, *DECISION_GRID])
                     + f" | {r['acc_start']:.2f} | {r['acc_end']:.2f} | {r['f1']:.3f} | "
                     f"{r['objective']:.4f} |")
    def describe(setting):
        return (", ".join(f"{k} {v:g}" for k, v in setting["ksfa"].items()) + "; "
                + ", ".join(f"{k} {v:g}" for k, v in setting["decision"].items()))

    if kept and same_setting(best, defaults):
        why = (f" (stage 1's choice, score {d_score:.4f}, is this grid's best; "
               "`tests/test_segmentation_calibration.py` checks they stay the choice).")
    elif kept and cue_lead:
        why = (f" — stage 1's choice, kept: without the reversal cue the grid's best ({describe(best)}) "
               f"scores {best_score:.4f}, {best_score - d_score:.4f} above its {d_score:.4f}, but with the "
               f"package's cue it leads by {cue_lead[-1]:.4f}, within the re-run margin {REOPEN_MARGIN:g} "
               "(`reopens`): its lead is in what the cue already mends.")
    elif kept:
        why = (f" — stage 1's choice, kept: it scores {d_score:.4f} on the calibration series, the "
               f"grid's best ({describe(best)}) {best_score:.4f}, within the re-run margin "
               f"{REOPEN_MARGIN:g} (`REOPEN_MARGIN`: scores move by about that between simulator releases); "
               "`tests/test_segmentation_calibration.py` checks the rule on this file.")
    else:
        why = (f" — the grid's best, {best_score - d_score:.4f} above stage 1's choice's "
               f"{d_score:.4f} ({cue_lead[-1]:.4f} with the package's reversal cue; both more than the "
               f"re-run margin {REOPEN_MARGIN:g}): the package's Inc-KSFA "
               "setting and STAGE1_DECISION must become this (then re-run start_calibration); "
               "`tests/test_segmentation_calibration.py` fails until they do.")
    lines += ["", "Chosen: " + describe(chosen) + why]
    if held:
        lines += ["", "## The choice against the previous release; held out (never used to choose): all but "
                  "the first set", "",
                  "| episodes | setting | start % | end % | F1@±3 | score |", "|---|---|---|---|---|---|"]
        for name, by in held.items():
            for label, s in by.items():
                lines.append(f"| {name} | {label} | {s[0]:.2f} | {s[1]:.2f} | {s[2]:.3f} | "
                             f"{objective(s):.4f} |")
    write_text(md_path, "\n".join(lines) + "\n")
    return [csv_path, md_path]
