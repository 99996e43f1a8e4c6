"""How long the played chain is, against the demonstrations, for both blends of eqs. (27)–(28).

Held out at initial covariances no report uses (γ 0.005 and 0.02, ρ 0.85), on the standard episodes
(``reproduce imitation``'s six) and the held-out ones (``reproduce imitation_heldout``'s: seed 1,
shuffled, 1.5 / 2.0 / 3.0 rad/s), libraries are learned from the true segments and from Inc-KSFA's
with ``LibraryConfig.blend`` ``"prior"`` (the release before) and ``"seen"`` (the default). For each
action its majority model's played chain (``imitate.chain_durations`` with ``imitate.occupancy``) is
compared with the action's mean demonstration length: ``short`` counts the actions whose chain lasts
under a quarter of it — the failure the ``"seen"`` blend removes (README, "Eqs. (27)–(28) on the states
and edges a demonstration adds"). No MJX: the chain alone. Writes results/chain_lengths.csv (one row
per episode set × γ × segments × blend). --quick: the standard episodes at γ 0.02 only.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

NAME = "chain_lengths"
HELP = "played chain length against the demonstrations for both library blends (held-out gamma)"

GAMMAS = (0.005, 0.02)
RHO = 0.85
SHORT = 0.25
FIELDS = ("episodes", "gamma", "segments", "blend", "actions", "short", "median_ratio")


def chain_ratios(learned, episodes, labels) -> dict[str, float]:
    """``{action: played chain frames / mean demonstration frames}`` for each action some segment of
    which was learned, by the action's majority model (library 0 of ``learned``)."""
    import jax.numpy as jnp
    import numpy as np

    from selfimitate_jax import imitate as im
    from selfimitate_jax import library

    state = learned.library(0)
    lab, mods = np.array(learned.labels), learned.models[0]
    out = {}
    for a in labels:
        sel = (lab == a) & (mods >= 0)
        if not sel.any():
            continue
        m = int(np.bincount(mods[sel]).argmax())
        _, stays = im.chain_durations(library.model_hmm(state, m), im.occupancy(state, jnp.asarray([m]))[0])
        demo = np.mean([int(ep.ends[i]) - int(ep.starts[i]) + 1 for ep in episodes
                        for i in range(len(ep.labels)) if ep.labels[i] == a])
        out[a] = float(np.sum(np.asarray(stays))) / float(demo)
    return out


def run(args) -> list[Path]:
    import numpy as np

    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax import library
    from selfimitate_jax.io import write_rows_csv
    from selfimitate_jax.reproductions import imitation, imitation_heldout
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate_batch

    quick = bool(getattr(args, "quick", False))
    sets = {"standard": [EpisodeSpec(ACTION_LABELS, s, g, noise=imitation.NOISE)
                         for s in (1.0, 2.5, 4.0) for g in ("fixed", "fluid")]}
    if not quick:
        sets["held out"] = [EpisodeSpec(ACTION_LABELS, s, g, seed=imitation_heldout.SEED, noise=imitation.NOISE,
                                        shuffle=True) for s in imitation_heldout.SPEEDS for g in ("fixed", "fluid")]
    rows = []
    for name, specs in sets.items():
        episodes = simulate_batch(specs)
        segs = {"true": [[(int(s), int(e)) for s, e in zip(ep.starts, ep.ends)] for ep in episodes],
                "Inc-KSFA": run_mod.segment_episodes(episodes)}
        for gamma in (GAMMAS[-1:] if quick else GAMMAS):
            for kind, table in segs.items():
                for blend in library.BLENDS[::-1]:  # prior, then seen
                    cfg = dataclasses.replace(library.default_config(), blend=blend)
                    learned = run_mod.learn_libraries(episodes, table, (RHO,), gamma, lib_cfg=cfg)
                    ratios = list(chain_ratios(learned, episodes, ACTION_LABELS).values())
                    rows.append({"episodes": name, "gamma": gamma, "segments": kind, "blend": blend,
                                 "actions": len(ratios), "short": int(sum(r < SHORT for r in ratios)),
                                 "median_ratio": round(float(np.median(ratios)), 4)})
                    r = rows[-1]
                    print(f"{name}, γ {gamma:g}, {kind} segments, blend {blend}: {r['short']}/{r['actions']} "
                          f"actions play under {SHORT:g} of their demonstrations "
                          f"(median ratio {r['median_ratio']:.2f})")
    args.out.mkdir(parents=True, exist_ok=True)
    return [write_rows_csv(args.out / "chain_lengths.csv", rows, FIELDS)]
