"""The decision rule on a camera's pixels: the same episodes rendered with 4 × 4 samples a pixel.

Table 3's renderer samples each pixel at its centre, so an edge jumps a whole pixel at once; a camera's
pixel gathers the light over its area (``sim.render_frames(supersample=)``). Every stage of the
segmentation calibration chose on centre-sampled frames, and on area-sampled ones the defaults score
lower on Table 3's six (results/codecs.md, notes: by 0.022–0.049 on five noise draws of the same poses).
This report measures the cost on other episodes too, asks whether the decision rule can give it back
without costing the centre-sampled picture, short pauses or other paces, and keeps the defaults.

Every episode is segmented twice with the package's Inc-KSFA setting: from its frames as cached
(``centre``) and from the same poses rendered with :data:`SUPERSAMPLE` × :data:`SUPERSAMPLE` samples a
pixel, with the same sensor noise draw (``area``). The decision points are :data:`GRID` (the package's
reversal cue and its other values), scored as every stage scores: mean (start % + end %)/200 + F1@±3.

- **Calibration series:** stage 3's eleven (``reversal_calibration``: stage 1's six at 2.5 rad/s and
  its five of mixed paces).
- **Checks**, scored over the whole grid: Table 3's six, stage 3's four fresh episodes, and the six
  with 0.25 s and 0.5 s pauses of results/pauses.md (1.0 / 2.5 / 4.0 rad/s).
- **Held out** (looked at for the named points only, after the choice): stage 1's "all six, noise seed
  1" and its two shuffled sets (1.5 / 2.0 / 3.0 rad/s; 1.75 / 3.25 rad/s at noise 0.015).

Named points: the package's ``defaults``; the ``calibration best`` (the best on the calibration series'
area picture among points that lose at most :data:`MARGIN` on its centre picture, the way a re-run of
a stage would choose); the ``candidate`` (of the points that gain more than :data:`MARGIN` there and lose
at most :data:`MARGIN` on the calibration centre picture and on every check set in either picture, the
one whose least gain over the checks is highest). The candidate is chosen with the checks in view, so
only the held-out sets judge it.

Writes results/area_sampling.csv (every grid point's scores; held-out columns for the named points) and
results/area_sampling.md. About 27 minutes on 2 CPU cores, nine of its episodes simulated and the rest
cached (43 episodes rendered at 16 samples a pixel, Inc-KSFA run twice on each, the grid scored on 27).
"""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np

NAME = "area_sampling"
HELP = "the decision rule on area-sampled pictures (a camera's pixels): what it can give back, and why not adopted"

SUPERSAMPLE = 4
PICTURES = ("centre", "area")
#: The decision axes scored (the package's values: τ 0.1, hysteresis 0.7, onset gate 3, min gap 2, join
#: gap 12, start lead 3; every other value and the reversal cue the package's).
GRID = dict(tau=(0.04, 0.05, 0.075, 0.1, 0.2), hysteresis=(0.5, 0.7), onset_gate=(2.0, 3.0), min_gap=(1, 2, 3),
            join_gap=(8, 12, 16, 20), start_lead=(2, 3, 4, 5))
QUICK_GRID = dict(tau=(0.1, 0.2), start_lead=(3, 4))
#: A re-run of any stage reopens the defaults only for a gain above this (segmentation_calibration).
MARGIN = 0.01
ROLES = ("defaults", "calibration best", "candidate")


def check_specs() -> dict:
    """The check sets, scored over the whole grid."""
    from selfimitate_jax.reproductions import pauses, reversal_calibration as rc
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    return {"Table 3's six": [EpisodeSpec(ACTION_LABELS, s, g, noise=0.01, seed=0)
                              for g in ("fixed", "fluid") for s in (1.0, 2.5, 4.0)],
            "stage 3's fresh four": rc.fresh_specs(),
            "0.25 s and 0.5 s pauses": [pauses.spec_of("fixed", p, None, s)
                                        for p in (0.25, 0.5) for s in pauses.SPEEDS]}


def heldout_specs() -> dict:
    """The held-out sets: stage 1's, but for the two that share Table 3's noise draw."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    sets = cal.heldout_sets()
    return {name: sets[name] for name in ("all six, noise seed 1", "shuffled, 1.5/2.0/3.0 rad/s, seed 1",
                                          "shuffled, 1.75/3.25 rad/s, seed 2, noise 0.015")}


def area_frames(ep) -> np.ndarray:
    """The episode's poses rendered with area-sampled pixels, with the episode's own noise draw."""
    from selfimitate_jax.sim import add_sensor_noise, load_model, render_frames

    clean = render_frames(load_model(), ep.qpos, supersample=SUPERSAMPLE)
    return add_sensor_noise(clean, ep.spec.noise, ep.spec.seed)


def picture_series(specs, progress: bool = True) -> dict:
    """For each picture, each episode's ``(ζ, starts, ends, turn, energy)`` with the package's setting."""
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.sim import simulate

    out = {p: [] for p in PICTURES}
    for spec in pbar(specs, enabled=progress, desc="episodes", unit="ep"):
        ep = simulate(spec, progress=False)
        for picture in PICTURES:
            r = segment_frames(ep.frames if picture == "centre" else area_frames(ep), progress=False)
            out[picture].append((np.asarray(r["zeta"]), np.asarray(ep.starts), np.asarray(ep.ends),
                                 np.asarray(r["turn"]), np.asarray(r["energy"])))
    return out


def grid_points(grid=GRID) -> list[dict]:
    """Every point of ``grid`` (a product of its axes), with the package's reversal threshold."""
    from selfimitate_jax import boundaries

    rev = float(boundaries.default_params().reversal)
    return [dict(zip(grid, v), reversal=rev) for v in itertools.product(*grid.values())]


def defaults_index(points, grid) -> int:
    """The index of the package's decision point among ``points`` (ValueError unless there once)."""
    from selfimitate_jax import boundaries

    py = boundaries.to_python(boundaries.default_params())
    hits = [i for i, p in enumerate(points) if all(np.isclose(p[k], py[k]) for k in grid)]
    if len(hits) != 1:
        raise ValueError(f"the grid must hold the package's decision point once, found {len(hits)}")
    return hits[0]


def choose(gain: dict, cal_set: str, checks) -> dict:
    """The named points' indices from each ``(set, picture)``'s gain over the defaults (grid arrays)."""
    area, centre = gain[(cal_set, "area")], gain[(cal_set, "centre")]
    fair = centre >= -MARGIN
    best = int(np.flatnonzero(fair)[np.argmax(area[fair])])
    least = np.min([gain[(s, p)] for s in checks for p in PICTURES], axis=0)
    ok = np.flatnonzero((area > MARGIN) & fair & (least >= -MARGIN))
    out = {"calibration best": best, "candidates": len(ok), "clear": int(np.sum((area > MARGIN) & fair))}
    out["candidate"] = int(ok[np.argmax(least[ok])]) if len(ok) else None
    return out


def run(args) -> list[Path]:
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.reproductions import segmentation_calibration as cal, reversal_calibration as rc

    quick = bool(getattr(args, "quick", False))
    grid = QUICK_GRID if quick else GRID
    points = grid_points(grid)
    params = cal.batched_params(points)
    cal_specs = cal.calibration_specs(quick) + ([] if quick else rc.pace_specs())
    checks = {"quick check": cal.calibration_specs(True)} if quick else check_specs()
    series = {"calibration series": picture_series(cal_specs)}
    series.update({name: picture_series(s) for name, s in checks.items()})
    rows = [{k: p[k] for k in grid} | {"role": ""} for p in points]
    for name, pic in pbar([(n, p) for n in series for p in PICTURES], desc="scoring the grid", unit="set"):
        for row, v in zip(rows, cal.objective(cal.score_grid(series[name][pic], params, len(points)))):
            row[column(name, pic)] = f"{float(v):.4f}"
    d = defaults_index(points, grid)
    named = choose_rows(rows, d)
    roles = {"defaults": d, **{r: named[r] for r in ROLES[1:] if named[r] is not None}}
    held = {} if quick else {name: picture_series(s) for name, s in heldout_specs().items()}
    for name in held:
        for pic in PICTURES:
            for row in rows:
                row[column(name, pic)] = ""
    for role, i in roles.items():
        rows[i]["role"] = ", ".join(r for r, j in roles.items() if j == i)
        for name, ser in {**series, **held}.items():
            for pic in PICTURES:
                if name in held:
                    v = cal.objective(cal.score_grid(ser[pic], cal.batched_params([points[i]]), 1))[0]
                    rows[i][column(name, pic)] = f"{float(v):.4f}"
                rows[i][column(name, pic) + " | missed"] = cal.match_counts(ser[pic], points[i])["missed"]
    command = f"selfimitate reproduce {NAME}" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)


def column(name: str, picture: str) -> str:
    return f"{name} | {picture}"


def grid_sets(rows) -> list[str]:
    """The sets scored over the whole grid (the calibration series first), from the rows' columns."""
    sets = list(dict.fromkeys(k.split(" | ")[0] for k in rows[0] if k.endswith(" | centre")))
    return [s for s in sets if all(r[column(s, p)] != "" for r in rows for p in PICTURES)]


def choose_rows(rows, d: int) -> dict:
    """:func:`choose` on the rows' scores as written (4 decimals), the defaults at row ``d``."""
    sets = grid_sets(rows)
    gain = {(s, p): np.array([float(r[column(s, p)]) for r in rows]) - float(rows[d][column(s, p)])
            for s in sets for p in PICTURES}
    return choose(gain, sets[0], sets[1:])


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    """results/area_sampling.csv (one row a grid point; missed counts and held-out scores for the named
    points) and the md made from those rows alone."""
    from selfimitate_jax.io import atomic_path, write_text

    csv_path, md_path = out / f"{NAME}.csv", out / f"{NAME}.md"
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, restval="")
            w.writeheader()
            w.writerows(rows)
    write_text(md_path, markdown(rows, command))
    return [csv_path, md_path]


def read_rows(path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def markdown(rows: list[dict], command: str) -> str:
    axes = [k for k in rows[0] if k != "role" and " | " not in k]
    sets = list(dict.fromkeys(k.split(" | ")[0] for k in rows[0] if k.endswith(" | centre")))
    by_role = {role: r for r in rows for role in r["role"].split(", ") if role}
    d = by_role["defaults"]
    named = choose_rows(rows, next(i for i, r in enumerate(rows) if r is d))
    for role in ROLES[1:]:
        chosen = None if named[role] is None else rows[named[role]]
        if chosen is not by_role.get(role):
            raise ValueError(f"the rows' {role} is not the one their scores choose")

    def num(r, name, pic):
        v = r.get(column(name, pic), "")
        return None if v == "" else float(v)

    lines = ["# Area-sampled pictures — the decision rule on a camera's pixels", "",
             f"Command: `{command}`", "",
             f"Each episode segmented twice with the package's Inc-KSFA setting: from its centre-sampled frames "
             f"(Table 3's renderer) and from the same poses rendered with {SUPERSAMPLE} × {SUPERSAMPLE} samples "
             "a pixel with the same noise draw (area). Score = (start % + end %)/200 + F1@±3, mean over a set's "
             "episodes; missed: true actions no segment is matched to. The module docstring says which sets "
             "choose, which check and which are held out.", "",
             "## What area sampling costs the defaults", "",
             "| episodes | centre | area | area − centre | missed (centre / area) |", "|---|---|---|---|---|"]
    for name in sets:
        c, a = num(d, name, "centre"), num(d, name, "area")
        lines.append(f"| {name} | {c:.4f} | {a:.4f} | {a - c:+.4f} | "
                     f"{d[column(name, 'centre') + ' | missed']} / {d[column(name, 'area') + ' | missed']} |")
    lines += ["", f"## The named points ({len(rows)} grid points: {', '.join(axes)})", ""]
    for role in ROLES:
        r = by_role.get(role)
        lines.append(f"- **{role}**: " + (", ".join(f"{k} {float(r[k]):g}" for k in axes) if r else "none"))
    lines += ["", f"Points that gain more than {MARGIN:g} on the calibration series' area picture and lose at "
              f"most {MARGIN:g} on its centre picture: {named['clear']}; of them, losing at most {MARGIN:g} on "
              f"every check set in either picture: {named['candidates']}.", "",
              "Gain over the defaults (score; missed actions in brackets, the defaults' first):", "",
              "| episodes | picture | " + " | ".join(r for r in ROLES[1:] if r in by_role) + " |",
              "|---|---|" + "---|" * sum(r in by_role for r in ROLES[1:])]
    for name in sets:
        for pic in PICTURES:
            cells = []
            for role in ROLES[1:]:
                if role not in by_role:
                    continue
                r = by_role[role]
                miss = f"{d[column(name, pic) + ' | missed']} → {r[column(name, pic) + ' | missed']}"
                cells.append(f"{num(r, name, pic) - num(d, name, pic):+.4f} ({miss})")
            lines.append(f"| {name} | {pic} | " + " | ".join(cells) + " |")
    lines += ["", NOTES.strip(), ""]
    return "\n".join(lines)


NOTES = """
## Notes

- **Where the cost is.** With the defaults, area sampling costs 0.027–0.040 on four sets, next to nothing
  on the short pauses (−0.002), and gains on the two shuffled held-out sets (+0.048, +0.005). Per episode
  (by hand, the same ζ) most of it is one action, BOD at 2.5 rad/s in Table 3's order:
  - Table 3's 2.5 rad/s pair (fixed and fluid) loses 0.045–0.085 on every noise draw: the calibration's
    first six series are three draws of it, and Table 3's six hold it once more. Each of those eight
    leaves BOD unmatched.
  - At 1.0 rad/s area sampling gains (+0.003 fixed, +0.022 fluid); at 4.0 rad/s it costs 0.031 and 0.086
    (the fluid one leaves LAR180 unmatched).
  - The paced and fresh episodes go both ways, −0.086 … +0.085.

  So codecs.md's "below the centre-sampled frames on each of five noise draws" was five draws of the same
  poses, not five pictures: what area sampling changes is which decisions near τ flip, episode by episode.
- **How little flips a decision.** codecs.md's area-sampled six (1.8003, by hand) are the 640×480 render
  box-averaged by 4; this report's are `render_frames(supersample=4)`, 1.7846. The two differ by one grey
  level in 1.2 % of the pixels (rounding), with the same noise draw. On the fluid 4.0 rad/s episode that
  is 1.7552 against 1.8205: LAR180 is unmatched in one and found in the other. The fixed 2.5 rad/s, fixed
  4.0 and fluid 1.0 rad/s episodes score the same within 0.0012 both ways (by hand). A set's score moves by
  about 0.01 for each decision that flips, so sets of six should be compared with that in mind.
- **Why BOD is lost.** In the area-sampled fixed 2.5 rad/s episode BOD's ζ peaks at 5.8 and 7.3, far above
  τ 0.1. But it dips below the low level for one frame (0.017) on the 6th frame after it crossed τ, one
  frame before its start would have been confirmed (min duration 6). The rule drops a pending start at its
  first frame below the low level, while a confirmed action bridges dips shorter than the min gap (2). The
  pieces after the dip are shorter than 6 frames, so BOD gets no segment at all. The centre-sampled ζ
  crosses τ two frames sooner (0.178 against 0.073) and is confirmed before the dip. The reversal cue plays
  no part (the same segments with it off).
- **Looked at, not built: a pending start that bridges a dip as an action does** (by hand, the NumPy
  reference rule with that one change). It finds the lost actions on the area picture (missed 6 → 0, 3 → 1,
  2 → 2, 2 → 0 on the calibration series, Table 3's six, the fresh four and the pauses; score +0.022 /
  +0.014 / −0.003 / +0.016). But it costs the centre-sampled picture −0.011 / −0.005 / −0.004 / −0.006,
  as more noise flickers become confirmed starts. On the held-out sets it gains only on the noise-seed-1
  six's area picture (+0.017, missed 2 → 0) and loses on both shuffled sets (centre −0.017 and −0.008,
  area −0.000 and −0.009). Two stricter variants (the dip's frames do not count toward the min duration;
  and also the frame after the dip must rise above the high level) cost the four sets' centre picture less
  (−0.007 … +0.001) and lose on the shuffled held-out sets as well (centre −0.012, −0.008; the noisier
  set's area −0.011).
- **The calibration best** (τ 0.04, join gap 20, lead 4: +0.040 on the calibration series' area picture)
  is what a stage re-run on these series would choose. Its checks refuse it:
  - −0.37 on the short pauses in both pictures: join gap 20 joins across a 0.5 s (15-frame) pause, and
    the calibration series pause 1 s or not at all;
  - −0.029 on Table 3's centre-sampled six, −0.031 on the fresh four's.
- **The candidate** (τ 0.1, hysteresis 0.5, lead 4) holds on every check (its least gain −0.003) and gains
  on two held-out sets in both pictures (+0.013 … +0.030). On the third, the noisier shuffled set (σ
  0.015), it loses 0.030 on the area picture (missed 2 → 4): its lower hysteresis keeps actions open
  through noise, and they merge.
- **The other six that hold on every check, held out** (by hand, on the same ζ). The three others with
  hysteresis 0.5 fail the noisier set's area picture as the candidate does (−0.021 … −0.045). The three
  with hysteresis 0.7 and onset gate 2 hold on all three held-out sets in both pictures: τ 0.1 with lead 3
  (+0.002 … +0.009) or lead 4 (−0.003 … +0.010), and τ 0.075 with lead 3 (−0.009 … +0.022). The first is
  the defaults with onset gate 2 alone: +0.017 / +0.005 on the calibration series (area / centre), −0.004
  … +0.018 on the checks (Table 3's six +0.010 / −0.002).
- **The defaults stay, for now.** The candidate that the report's rule names fails a held-out set. Onset
  gate 2 gains almost everywhere, but by less than the margin on each held-out set, and it was found with
  them in view. Adopting it would re-make every report, so it is left for a calibration on fresh sets.
  Judged since on 24 fresh episodes by a rule stated first (results/fresh_episodes.md): +0.0025, and
  −0.021 on the faster fixed episodes, whose starts it traces back into short pauses; the defaults stay.
  The one mechanism found, a pending start's dip, costs the centre-sampled picture about what it gives the
  area one. Table 3 and every other report keep Table 3's renderer, one sample a pixel.
- Made on the AVX-512 host of README's "Across machines" (Table 3's frames score 1.8246 there, against
  1.8267 on Table 3's host), with episodes simulated there; 27 minutes.
"""
