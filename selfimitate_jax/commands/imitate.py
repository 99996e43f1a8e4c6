"""The observer imitates: it is shown each action, recognises it with its library, and performs the
recognised model in MJX from its TGAR-HMM alone; the result is measured against the demonstrations.

LIBRARY.npz is an action library (library.save_library) with its segment record LIBRARY.segments.json
beside it (which episodes, which frames each model learned and their ground-truth labels; written by
`selfimitate reproduce imitation` or selfimitate_jax.imitate_run.save_learned).

Recognition: every demonstration of the action (its true frames in the episodes) is scored against
every learned model with the library's own rule (per-frame log-likelihood) and votes for its best
model; the model with the most votes (ties: higher mean score) performs the action. An action whose
segments were merged into another action's model performs that model, and its error shows it. The CSV
also gives the model whose learned segments' majority label is the action (majority_model, -1 if none;
evaluation only) and whether the two agree.

Generation: the model's most likely state chain with expected stays (the frames each state's node won
per learned segment that visited it); --method sample draws a state path instead. Time normalisation:
both the imitation and each demonstration are resampled to 64 points. Errors: joint MSE (rad², 20 joints),
hand and foot position error (cm, torso frame), whether the observer stayed upright.

A library without that record (e.g. from `selfimitate learn`) needs --episodes (episode .npz files from
`selfimitate simulate`, with ground truth: the demonstrations) and optionally --segments (one JSON per
episode, as for `selfimitate learn`): for the evaluation columns each segment is then given to the model
that explains it best and each model takes the majority label of its segments.

Writes DIR/imitation.csv (one row per action) and DIR/imitation.mp4 (demonstrator | imitation, OpenCV).

--play [MODELS] plays the library's models as learned instead, with no demonstration to recognise (a
library learned from a robot's joint log has none): each model's motion (the same generation) at the
library's frame rate, written as DIR/model_K.csv (a time column and the channels the library learned, in
the units they were recorded in: readable again as a feature stream); when the channels are the DARwIn-OP's
20 joints (named as assets/darwin_op.xml names its joints, any order, in angles; a library learned from
episodes) the observer performs each in MJX and is judged for upright. DIR/play.csv: one row per model
(its segments, nodes, chain states, frames, seconds, upright); DIR/play.mp4: the performances. MODELS:
comma-separated model numbers, or all (the default). --rate HZ writes the trajectories at a controller's
rate instead (linear in time).

examples:
  selfimitate reproduce imitation     # says where it kept its library: by default the one below
  selfimitate imitate ~/.cache/selfimitate_jax/imitation/library.npz --out /tmp/imit
  selfimitate imitate lib.npz --actions RAR90,RKE --mirror --out /tmp/imit --no-video
  selfimitate learn ep.npz --out lib.npz && selfimitate imitate lib.npz --episodes ep.npz --out /tmp/imit
  selfimitate learn robot_joints.csv --segments seg.json --out lib.npz
  selfimitate imitate lib.npz --play --out /tmp/play
  selfimitate imitate lib.npz --play 0,3 --mirror --out /tmp/play
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

NAME = "imitate"
HELP = "the observer robot performs the learned primitives of a library (MJX) and is scored"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("library", type=Path, metavar="LIBRARY.npz", help="a learned action library")
    p.add_argument("--actions", default=None, metavar="LIST",
                   help="comma-separated Table 3 labels to imitate (default: every action demonstrated "
                        "in the episodes)")
    p.add_argument("--mirror", action="store_true",
                   help="imitate a partner facing the observer: right and left swap (signs from the MJCF)")
    p.add_argument("--method", choices=("expected", "sample"), default="expected",
                   help="generation: most likely chain with expected stays (default) or a sampled path")
    p.add_argument("--episodes", type=Path, nargs="+", default=None, metavar="EP.npz",
                   help="demonstration episodes, for a library without a segment record (recognition)")
    p.add_argument("--segments", type=Path, action="append", default=None, metavar="SEG.json",
                   help="with --episodes: segments of each episode (repeat once per episode, in order); "
                        "default: the episodes' true actions")
    p.add_argument("--play", nargs="?", const="all", default=None, metavar="MODELS",
                   help="play these models as learned (comma-separated numbers; alone: all), no recognition: "
                        "trajectories written, and performed in MJX when the library learned the DARwIn-OP's "
                        "20 joints")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="with --play: write the trajectories at this many samples a second (a controller's "
                        "rate; linear in time), not at the library's frame rate")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side video")


def run(args: argparse.Namespace) -> int:
    from selfimitate_jax import imitate as im
    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax.commands.simulate import parse_actions
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sim import load_model

    from selfimitate_jax.io import check_creatable_folder, check_file

    check_creatable_folder(args.out)  # created (with its parents) only once the inputs have loaded
    from selfimitate_jax.sim.actions import check_labels

    if args.rate is not None and not (args.play is not None and math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"--rate {args.rate:g} " + ("must be a positive number of samples a second"
                                                    if args.play is not None else "applies with --play only"))
    if args.play is not None:
        given = [f for f, v in (("--episodes", args.episodes), ("--segments", args.segments),
                                ("--actions", args.actions)) if v]
        if given:
            raise InputError(f"--play plays the library's own models: {', '.join(given)} belong to recognition "
                             "(imitate without --play)")
        return _play(args)
    actions = None if args.actions is None else check_labels(parse_actions(args.actions))
    if args.segments and not args.episodes:
        raise InputError("--segments applies with --episodes only (the segments of those episodes); "
                         "without --episodes the library's own segment record is used")
    if args.episodes:
        from selfimitate_jax.commands.learn import load_segments
        from selfimitate_jax.sim import load_episode

        check_file(args.library, "library file")
        episodes = []
        for path in args.episodes:
            check_file(path, "episode file")
            episodes.append(load_episode(path))
        segments = None
        if args.segments:
            if len(args.segments) != len(episodes):
                raise InputError(f"{len(args.segments)} --segments files for {len(episodes)} episodes")
            segments = [load_segments(p, ep.num_frames) for p, ep in zip(args.segments, episodes)]
        learned = run_mod.recognise(args.library, episodes, segments)
    else:
        learned, episodes = run_mod.load_learned(args.library)
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = im.ImitateConfig(method=args.method)
    model = load_model()
    result = run_mod.imitate(cfg, learned, episodes, actions=actions, mirror=args.mirror, model=model)
    earlier = ["imitation.mp4"] if (args.out / "imitation.csv").is_file() else []  # an earlier run's video
    csv_path = run_mod.write_csv(args.out / "imitation.csv", result.rows)
    print(f"wrote {csv_path}")
    if not args.no_video:
        video = run_mod.write_video(args.out / "imitation.mp4", run_mod.panels(result, episodes, model))
        print(f"wrote {video}")
    _drop_earlier(args.out, [] if args.no_video else ["imitation.mp4"], earlier)
    s = run_mod.summary(result.rows)
    print(f"{s['actions']} actions: joint MSE mean {s['joint_mse_mean']:.4g} max {s['joint_mse_max']:.4g} rad²; "
          f"hand {s['hand_cm_mean']:.2f} cm (max {s['hand_cm_max']:.2f}); foot {s['foot_cm_mean']:.2f} cm "
          f"(max {s['foot_cm_max']:.2f}); {run_mod.upright_text(s)}; "
          f"recognised model = majority model for {s['agrees']}/{s['actions']}")
    return 0


def _play(args: argparse.Namespace) -> int:
    import sys

    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax import library
    from selfimitate_jax import play

    state, cfg, _ = library.load_library(args.library)
    channels = play.library_channels(args.library, cfg.tgarm.dim)
    models = play.parse_models(args.play, int(state.num_models))
    played = play.generate(state, models, method=args.method)
    if args.mirror:
        played = play.mirrored(played, channels)
    args.out.mkdir(parents=True, exist_ok=True)
    earlier = _earlier_play(args.out)
    wrote_video = False
    rows = []
    for b, m in enumerate(models):
        path = play.write_trajectory(args.out / f"model_{m}.csv", played.targets[b], int(played.num_frames[b]),
                                     channels, args.rate)
        rows.append({"model": m, "segments": int(played.segments[b]), "nodes": int(played.nodes[b]),
                     "chain_states": int(played.chain_states[b]), "frames": int(played.num_frames[b]),
                     "seconds": float(played.num_frames[b] / channels.fps), "performed": False, "upright": None,
                     "max_tilt_deg": None, "min_height_fraction": None, "clipped_frames": None,
                     "mirror": bool(args.mirror),
                     "trajectory": path.name})
    frames = int(played.num_frames.sum())
    line = (f"played {len(models)} model{'s' if len(models) != 1 else ''} ({frames} frames, "
            f"{frames / channels.fps:.1f} s at {channels.fps:g} fps; channels "
            f"{', '.join(f'{n} [{u}]' for n, u in zip(channels.names[:3], channels.units[:3]))}"
            f"{', ...' if len(channels.names) > 3 else ''})")
    if play.darwin_columns(channels) is None:
        print(f"selfimitate imitate: {args.library}'s channels are not the DARwIn-OP's 20 joints "
              f"({channels.source}): the motions are written, not performed in MJX", file=sys.stderr)
    else:
        from selfimitate_jax.sim import load_model

        model = load_model()
        perf = play.perform(played, channels, model=model)
        for b, r in enumerate(rows):
            r.update(performed=True, upright=bool(perf.upright[b]), max_tilt_deg=float(perf.max_tilt_deg[b]),
                     min_height_fraction=float(perf.min_height_fraction[b]), clipped_frames=int(perf.clipped[b]))
        if perf.clipped.any():
            print(f"selfimitate imitate: warning: {int((perf.clipped > 0).sum())} of {len(models)} models command "
                  f"joints past their actuators' ranges ({int(perf.clipped.sum())} frames at 30 fps, clipped; "
                  f"play.csv's clipped_frames): a log whose zero or sign is not the MJCF's?", file=sys.stderr)
        fell = [str(m) for m, ok in zip(models, perf.upright) if not ok]
        line += (f"; performed in MJX: upright {int(perf.upright.sum())}/{len(models)}"
                 + (f" (fell: model {', '.join(fell)})" if fell else ""))
        if not args.no_video:
            video = run_mod.write_video(args.out / "play.mp4", play.panels(perf, models, model))
            print(f"wrote {video}")
            wrote_video = True
    table = play.write_table(args.out / "play.csv", rows)
    _drop_earlier(args.out, [r["trajectory"] for r in rows] + (["play.mp4"] if wrote_video else []), earlier)
    at = "" if args.rate is None else f" at {args.rate:g} Hz"
    print(f"wrote {table} and {len(models)} trajectories model_K.csv{at} in {args.out}")
    print(line)
    return 0


def _earlier_play(folder) -> list[str]:
    """The files an earlier ``--play`` into ``folder`` wrote: the trajectories its play.csv names
    (``model_K.csv``), and play.mp4."""
    import csv
    import re

    table = folder / "play.csv"
    if not table.is_file():  # no earlier --play here: nothing is taken for its output
        return []
    names = ["play.mp4"]
    try:
        with open(table, newline="") as f:
            names += [r["trajectory"] for r in csv.DictReader(f)
                      if re.fullmatch(r"model_\d+\.csv", r.get("trajectory") or "")]
    except (OSError, KeyError, csv.Error, UnicodeDecodeError):
        pass  # not ours to read: none of the trajectories it may name is removed
    return names


def _drop_earlier(folder, written, earlier) -> None:
    """Remove what an earlier run wrote into ``folder`` and this one did not write again (a video with
    --no-video, trajectories of models not played now), so the folder holds one run: said on stderr."""
    import sys

    gone = []
    for name in dict.fromkeys(earlier):
        path = folder / name
        if name not in written and path.is_file():
            path.unlink()
            gone.append(name)
    if gone:
        names = ", ".join(sorted(gone)[:4]) + (", ..." if len(gone) > 4 else "")
        print(f"selfimitate imitate: removed {len(gone)} file{'s' if len(gone) != 1 else ''} an earlier run "
              f"wrote into {folder} ({names})", file=sys.stderr)
