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
both the imitation and each demonstration are resampled to 64 points. Errors: joint MSE (rad², 20 joints), hand and foot
position error (cm, torso frame), whether the observer stayed upright.

A library without that record (e.g. from `selfimitate learn`) needs --episodes (episode .npz files from
`selfimitate simulate`, with ground truth: the demonstrations) and optionally --segments (one JSON per
episode, as for `selfimitate learn`): for the evaluation columns each segment is then given to the model
that explains it best and each model takes the majority label of its segments.

Writes DIR/imitation.csv (one row per action) and DIR/imitation.mp4 (demonstrator | imitation, OpenCV).

examples:
  selfimitate imitate results/imitation_library.npz --out /tmp/imit
  selfimitate imitate lib.npz --actions RAR90,RKE --mirror --out /tmp/imit --no-video
  selfimitate learn ep.npz --out lib.npz && selfimitate imitate lib.npz --episodes ep.npz --out /tmp/imit
"""

from __future__ import annotations

import argparse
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
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side video")


def run(args: argparse.Namespace) -> int:
    from selfimitate_jax import imitate as im
    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax.commands.simulate import parse_actions
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sim import load_model

    from selfimitate_jax.io import check_creatable_folder

    check_creatable_folder(args.out)  # created (with its parents) only once the inputs have loaded
    from selfimitate_jax.sim.actions import check_labels

    actions = None if args.actions is None else check_labels(parse_actions(args.actions))
    if args.segments and not args.episodes:
        raise InputError("--segments applies with --episodes only (the segments of those episodes); "
                         "without --episodes the library's own segment record is used")
    if args.episodes:
        from selfimitate_jax.commands.learn import load_segments
        from selfimitate_jax.sim import load_episode

        if not args.library.is_file():
            raise InputError(f"library file {args.library} does not exist")
        episodes = []
        for path in args.episodes:
            if not path.is_file():
                raise InputError(f"episode file {path} does not exist")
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
    csv_path = run_mod.write_csv(args.out / "imitation.csv", result.rows)
    print(f"wrote {csv_path}")
    if not args.no_video:
        video = run_mod.write_video(args.out / "imitation.mp4", run_mod.panels(result, episodes, model))
        print(f"wrote {video}")
    s = run_mod.summary(result.rows)
    print(f"{s['actions']} actions: joint MSE mean {s['joint_mse_mean']:.4g} max {s['joint_mse_max']:.4g} rad²; "
          f"hand {s['hand_cm_mean']:.2f} cm (max {s['hand_cm_max']:.2f}); foot {s['foot_cm_mean']:.2f} cm "
          f"(max {s['foot_cm_max']:.2f}); {run_mod.upright_text(s)}; "
          f"recognised model = majority model for {s['agrees']}/{s['actions']}")
    return 0
