"""Held-out fresh episodes: the decision defaults against the alternatives the earlier reports left open,
on 24 episodes that no report had used, judged by a rule stated before they were scored.

The stages chose the defaults on series where six of eleven are one pair of poses (Table 3's 2.5 rad/s,
results/area_sampling.md). That report left onset gate 2 open: it gained on every held-out set there
(+0.002 … +0.009), under the re-run margin. Here the defaults and four alternatives decide the same ζ of
24 fresh episodes (:data:`EPISODES`, seeds 31–54): the 30 actions in a shuffled order, the fixed and
fluid groups in turn, twelve ranges of peak joint speed from 0.8 to 4.5 rad/s (three at one pace), the
fixed episodes' pauses 1 s, 0.5–1.5 s, 0.25–0.75 s and 1–2 s in turn, sensor noise 0.008–0.014. Inc-KSFA
and everything else are the package's; ζ, the motion cue and the energy are ``selfimitate segment``'s.

The rule (:func:`verdict`): a point replaces the defaults only if its mean gain over the 24 is at least
:data:`MARGIN` (the stages' re-run margin) and it loses at most :data:`MARGIN` on each quarter (group ×
the slower or faster half: the middle of its speed range ≤ 2.0 rad/s or above; six episodes each).

Writes results/fresh_episodes.csv (one row per episode and point) and results/fresh_episodes.md.
"""

from __future__ import annotations

from pathlib import Path

NAME = "fresh_episodes"
HELP = "the decision defaults against the alternatives left open, on 24 fresh episodes, by a rule stated first"

MARGIN = 0.01
#: The alternatives, as changes to the package's decision defaults.
POINTS = {
    "defaults": {},
    "onset gate 2": dict(onset_gate=2.0),
    "onset gate 2, start lead 4": dict(onset_gate=2.0, start_lead=4),
    "τ 0.075, onset gate 2": dict(tau=0.075, onset_gate=2.0),
    "hysteresis 0.5, start lead 4": dict(hysteresis=0.5, start_lead=4),
}
_SPEEDS = ((0.8, 1.6), (1.0, 3.0), (1.25, None), (1.5, 2.5), (1.75, None), (2.0, 4.0),
           (2.5, 4.5), (3.0, 4.5), (3.25, None), (1.2, 2.0), (2.2, 3.2), (3.5, 4.5))
_PAUSES = ((None, None), (0.5, 1.5), (0.25, 0.75), (1.0, 2.0))
_NOISES = (0.008, 0.01, 0.012, 0.014)
#: The episodes (EpisodeSpec fields, all shuffled): the two groups in turn at each of twelve speed
#: ranges, the pauses and noise levels in turn.
EPISODES = tuple(
    dict(speed=_SPEEDS[i // 2][0], speed_max=_SPEEDS[i // 2][1], group=("fixed", "fluid")[i % 2],
         noise=_NOISES[i % 4], seed=31 + i,
         **(dict(pause=_PAUSES[(i // 2) % 4][0], pause_max=_PAUSES[(i // 2) % 4][1]) if i % 2 == 0 else {}))
    for i in range(24))
FIELDS = ("episode", "seed", "group", "speed", "speed_max", "pause", "pause_max", "noise", "quarter", "point",
          "acc_start", "acc_end", "f1", "segments", "actions")


def quarter(spec: dict) -> str:
    """The episode's quarter: its group and the slower or faster half of the speed ranges."""
    top = spec.get("speed_max") or spec["speed"]
    return f"{spec['group']}, {'slower' if (spec['speed'] + top) / 2 <= 2.0 else 'faster'}"


def evaluate(episodes=EPISODES, points=POINTS, actions=None, progress=True) -> list[dict]:
    """One row per episode and point: the episode's ζ (``selfimitate segment``'s defaults) decided by
    each point, scored as Table 3 (F1 within ±3 frames)."""
    from selfimitate_jax import boundaries
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    params = {k: boundaries.replace_params(boundaries.default_params(), **v) for k, v in points.items()}
    rows = []
    for i, spec in enumerate(pbar(episodes, enabled=progress, desc="fresh episodes", unit="episode")):
        ep = simulate(EpisodeSpec(tuple(actions or ACTION_LABELS), shuffle=True, **spec), progress=False)
        res = segment_frames(ep.frames, progress=False)
        for name, bp in params.items():
            segs = boundaries.segment_series(res["zeta"], bp, res["turn"], res["energy"])[0]
            sc = score_segments(segs, ep.starts, ep.ends, margin=3)
            rows.append(dict(episode=i, seed=spec["seed"], group=spec["group"], speed=spec["speed"],
                             speed_max=spec.get("speed_max"), pause=spec.get("pause"),
                             pause_max=spec.get("pause_max"), noise=spec["noise"], quarter=quarter(spec),
                             point=name, acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1,
                             segments=len(segs), actions=len(ep.starts)))
    return rows


def _score(r: dict) -> float:
    return (r["acc_start"] + r["acc_end"]) / 200 + r["f1"]


def verdict(rows: list[dict], margin: float = MARGIN) -> dict:
    """Per point: ``score`` (the mean over the episodes of (start % + end %) / 200 + F1), ``gain`` over the
    defaults, ``quarters`` (the gain on each quarter), ``least`` (the lowest of those) and ``replaces``:
    a gain of at least ``margin`` that loses at most ``margin`` on every quarter."""
    import numpy as np

    points = list(dict.fromkeys(r["point"] for r in rows))
    if "defaults" not in points:
        raise ValueError("the rows hold no 'defaults' point to judge against")
    quarters = list(dict.fromkeys(r["quarter"] for r in rows))

    def mean(point, q=None):
        return float(np.mean([_score(r) for r in rows if r["point"] == point and q in (None, r["quarter"])]))

    out = {}
    for p in points:
        gain = mean(p) - mean("defaults")
        qs = {q: mean(p, q) - mean("defaults", q) for q in quarters}
        least = min(qs.values())
        out[p] = dict(score=mean(p), gain=gain, quarters=qs, least=least,
                      replaces=p != "defaults" and gain >= margin and least >= -margin)
    return out


def read_rows(path) -> list[dict]:
    """The rows of a fresh_episodes CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.io import read_rows_csv

    return read_rows_csv(path, texts=("group", "quarter", "point"), ints=("episode", "seed", "segments", "actions"))


def _range(lo, hi, unit: str) -> str:
    return f"{lo:g} {unit}" if hi is None else f"{lo:g}–{hi:g} {unit}"


def markdown(rows: list[dict], command: str) -> str:
    v = verdict(rows)
    points = list(v)
    quarters = list(next(iter(v.values()))["quarters"])
    n = len({r["episode"] for r in rows})
    lines = [
        "# Held-out fresh episodes — the decision defaults against the alternatives left open",
        "",
        f"Command: `{command}`",
        "",
        f"{n} episodes no report had used (seeds {min(r['seed'] for r in rows)}–{max(r['seed'] for r in rows)}; "
        "the 30 actions shuffled, the groups in turn, twelve speed ranges, four pauses and four noise levels: "
        "`fresh_episodes.EPISODES`), each segmented once by Inc-KSFA with the package's defaults, and its ζ "
        "decided by each point (changes to the decision defaults). Score: the mean over the episodes of "
        f"(start % + end %)/200 + F1@±3. The rule, stated before the episodes were scored: a point replaces "
        f"the defaults only with a gain of at least {MARGIN} that loses at most {MARGIN} on every quarter.",
        "",
        "| point | score | gain | " + " | ".join(quarters) + " | replaces the defaults |",
        "|---" * (4 + len(quarters)) + "|",
    ]
    for p in points:
        d = v[p]
        cells = " | ".join(f"{d['quarters'][q]:+.4f}" for q in quarters)
        lines.append(f"| {p} | {d['score']:.4f} | {d['gain']:+.4f} | {cells} | "
                     f"{'—' if p == 'defaults' else 'yes' if d['replaces'] else 'no'} |")
    lines += ["", "Per episode: the defaults' start % / end % / F1 (segments / actions) and each other "
              "point's gain.", "",
              "| seed | group | peak speed | pause | noise σ | defaults | "
              + " | ".join(p for p in points if p != "defaults") + " |",
              "|---" * (5 + len(points)) + "|"]
    by = {(r["episode"], r["point"]): r for r in rows}
    for e in sorted({r["episode"] for r in rows}):
        d = by[(e, "defaults")]
        pause = "—" if d["group"] == "fluid" else _range(d["pause"] or 1.0, d["pause_max"], "s")
        gains = " | ".join(f"{_score(by[(e, p)]) - _score(d):+.4f}" for p in points if p != "defaults")
        lines.append(f"| {d['seed']} | {d['group']} | {_range(d['speed'], d['speed_max'], 'rad/s')} | {pause} | "
                     f"{d['noise']:g} | {d['acc_start']:.2f} / {d['acc_end']:.2f} / {d['f1']:.3f} "
                     f"({d['segments']}/{d['actions']}) | {gains} |")
    return "\n".join(lines) + "\n" + NOTES


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "fresh_episodes.csv", rows, FIELDS), out / "fresh_episodes.md"
    write_text(md_path, markdown(rows, command))
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(EPISODES[:2] if quick else EPISODES, actions=("RAR90", "RAL90") if quick else None)
    command = "selfimitate reproduce fresh_episodes" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)


NOTES = """
## Notes

- **No point replaces the defaults.** Onset gate 2 gains +0.0025 over the 24: +0.006 and +0.025 on the
  slower fixed and fluid quarters, 0 on the faster fluid one, but −0.021 on the faster fixed one. With τ
  0.075 it clears the margin overall (+0.0107) and loses −0.014 there; with start lead 4 it loses
  −0.044 there. results/area_sampling.md's candidate (hysteresis 0.5, start lead 4) gains +0.004 and
  loses −0.011 there.
- **Where onset gate 2 loses:** the fixed episodes at 2.2–4.5 rad/s with pauses of 0.25–0.75 s (seeds 43
  and 51: −0.039 and −0.071). They keep their segment counts (33 and 34), but starts move off the truth
  (start % 94.0 → 91.7 and 92.5 → 90.5) and out of the ±3 frames (F1 0.934 → 0.909, 0.876 → 0.824).
  Most starts that move come one frame earlier; three are traced back 7, 8 and 13 frames into pauses
  of 13–15 frames (by hand, matching each episode's segments to its actions). It gains most on the
  slower fluid episodes (seed 50, 1.2–2.0 rad/s: +0.086, F1 0.734 → 0.811; seed 38: +0.045), and
  elsewhere moves little (20 of the 24 within ±0.02).
- So the question area_sampling.md left for a calibration on fresh sets is answered for these points:
  the defaults stay. A lower onset gate would want to know the pause it traces into, which the online
  rule does not.
- The episodes were chosen by a pattern fixed before any was scored (the groups in turn, twelve speed
  ranges, four pauses and four noise levels in turn: `EPISODES`), and the rule with them. The four
  alternatives are those results/area_sampling.md named or judged by hand: its candidate, and onset
  gate 2 alone, with start lead 4 and with τ 0.075. A scratch run of the same 24 had scored the points with
  one error: the fifth point's hysteresis was dropped (the calibration's batched points need the same
  keys), so it was scored as start lead 4 alone (−0.0007). This report builds each point from the
  package's defaults (`boundaries.replace_params`).
- Made on the AVX-512 host of README's "Across machines". The episodes are new, so there are no
  committed numbers from the other host to compare with.
"""
