"""Batched sweeps over ρ × γ × τ × σ: one compiled, vmapped (and sharded) program per chunk of the grid.

The stages that do not depend on a grid axis are computed once (DESIGN.md, "JAX shape"):

1. the episodes are simulated (or read from the episode cache);
2. ζ is computed once per (episode, σ) by Inc-KSFA — it does not depend on τ, ρ or γ;
3. per (σ, τ) the online boundary decision turns ζ into segments (cheap), scored against the ground truth;
   the segments' joint angles are padded into one fixed-shape table per (σ, τ);
4. the grid points (ρ, γ, index of their (σ, τ) table) are a batch axis: TGARM + TGAR-HMM learning of the
   whole action library is ``vmap``-ped over them and the batch is sharded over ``jax.devices()``.

Each finished chunk is written atomically under ``DIR/chunks/``; ``DIR/manifest.json`` holds the config's
digest, so a killed sweep rerun with the same command resumes at the first unfinished chunk, and a changed
config refuses to mix with old results unless ``restart=True``.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import json
import math
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from selfimitate_jax.errors import InputError
from selfimitate_jax.io import atomic_path, progress, write_text
from selfimitate_jax.sweep_config import SweepConfig, grid_points

COLUMNS = (
    "rho", "gamma", "tau", "sigma", "num_samples", "num_nodes", "compression_ratio", "mse", "mse_nodes",
    "overflow",
    "seg_f1", "seg_acc_start", "seg_acc_end", "num_segments", "num_models", "purity", "adjusted_rand",
    "num_samples_learned", "node_overflow", "model_overflow",
)
MANIFEST_VERSION = 2  # 2: the mse_nodes column
#: The XLA flag that makes a GPU sweep the same bits from one process to the next. Without it MJX's
#: simulation on a GPU is not: two processes on one H200 gave different joint angles for every episode
#: of sweeps/vigilance.toml, and 220 / 223 segments at τ 0.15, then in its grid (XLA's autotuning off did
#: not change that); with it the joints, frames, ζ and segments were identical, at ≈ 20 % more time to simulate
#: (results/gpu/determinism/, benchmarks/device_determinism.sh). The CPU is deterministic without it.
DETERMINISTIC_FLAG = "--xla_gpu_deterministic_ops=true"


def deterministic_ops(platform: str, xla_flags: str | None = None) -> bool:
    """Whether this process's results repeat bit for bit on ``platform`` (``"cpu"``, ``"gpu"``, …):
    always on the CPU, on a GPU only with :data:`DETERMINISTIC_FLAG` in ``XLA_FLAGS``."""
    if platform != "gpu":
        return True
    flags = os.environ.get("XLA_FLAGS", "") if xla_flags is None else xla_flags
    return DETERMINISTIC_FLAG in flags.split()


# ----------------------------------------------------------------------------------------------- stages
def episode_specs(cfg: SweepConfig):
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    e = cfg.episodes
    actions = ACTION_LABELS if e.actions == "all" else tuple(e.actions)
    # the pauses are the fixed group's; a fluid episode has none
    return [EpisodeSpec(actions=tuple(actions), speed=s, group=g, seed=seed, noise=e.noise, shuffle=e.shuffle,
                        pause=e.pause if g == "fixed" else None, pause_max=e.pause_max if g == "fixed" else None,
                        speed_max=e.speed_max)
            for s in e.speeds for g in e.groups for seed in e.seeds]


def sigma_tau_axes(cfg: SweepConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The σ and τ axes of a ``segments = "ksfa"`` sweep: the config's, else the package's default, each
    default as the shortest decimal that gives its float32 back (0.025, not 0.025000000372529), which is
    how results.csv records it; the programs see the same float32 either way."""
    from selfimitate_jax import boundaries, ksfa

    def default(x) -> tuple[float]:
        return (float(str(np.float32(x))),)

    return (cfg.sigma or default(ksfa.default_params().sigma), cfg.tau or default(boundaries.default_params().tau))


def load_episodes(cfg: SweepConfig, show_progress: bool = True):
    """Simulated episodes of the config (one vmapped MJX rollout for those not cached yet)."""
    from selfimitate_jax.sim import simulate_batch

    return simulate_batch(episode_specs(cfg), progress=show_progress)


def _pad_stack(arrays: list[np.ndarray], multiple: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Stack (T_i, ...) arrays padded to one length (a multiple of ``multiple``: one compiled program
    serves episodes of any length) with a ``valid`` mask (E, T)."""
    length = _round_up(max(len(a) for a in arrays), multiple)
    out = np.zeros((len(arrays), length) + arrays[0].shape[1:], arrays[0].dtype)
    valid = np.zeros((len(arrays), length), bool)
    for i, a in enumerate(arrays):
        out[i, :len(a)] = a
        valid[i, :len(a)] = True
    return out, valid


def compute_zeta(episodes, sigmas, show_progress: bool = True, with_energy: bool = False):
    """ζ per (σ, episode): one jit-compiled Inc-KSFA scan, vmapped over σ and over the episodes
    (padded to a common length with a ``valid`` mask); and each episode's motion cue
    (:func:`selfimitate_jax.boundaries.motion_turn` of the same preprocessed frames, at Inc-KSFA's lag),
    the reversal rule's input, the same for every σ and τ. Returns ``(zetas, turns)``, and with
    ``with_energy`` ``(zetas, turns, energies)``: each episode's motion energy
    (:func:`selfimitate_jax.boundaries.motion_energy`), the bridge's input (``bridge`` > 0)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries
    from selfimitate_jax import frames as frames_mod
    from selfimitate_jax import ksfa

    kcfg = ksfa.default_config()
    base = ksfa.default_params()

    def run_one(sigma, xs, valid):
        params = base._replace(sigma=jnp.asarray(sigma, base.sigma.dtype))
        _, info = ksfa.run(kcfg, params, xs, valid)
        return info.zeta

    over_episodes = jax.vmap(run_one, in_axes=(None, 0, 0))
    program = jax.jit(jax.vmap(over_episodes, in_axes=(0, None, None)))
    xs, valid = _pad_stack([frames_mod.preprocess(ep.frames, size=kcfg.frame_size) for ep in episodes])
    sig = jnp.asarray(np.asarray(sigmas), dtype=base.sigma.dtype)
    with progress(total=1, desc=f"Inc-KSFA ζ ({len(episodes)} episodes × {len(sigmas)} σ)",
                  enabled=show_progress) as bar:
        zeta = np.asarray(program(sig, jnp.asarray(xs), jnp.asarray(valid)))  # (σ, E, T)
        bar.update(1)
    # the cue is causal (frames t, t − lag, t − 2·lag), so the padding after an episode does not reach it
    turn = np.asarray(jax.jit(jax.vmap(lambda x: boundaries.motion_turn(x, kcfg.lag)))(jnp.asarray(xs)))
    out = ([[zeta[k, e, :len(ep.frames)] for e, ep in enumerate(episodes)] for k in range(len(sigmas))],
           [turn[e, :len(ep.frames)] for e, ep in enumerate(episodes)])
    if not with_energy:
        return out
    # causal too (frames t and t − BRIDGE_LAG)
    energy = np.asarray(jax.jit(jax.vmap(boundaries.motion_energy))(jnp.asarray(xs)))
    return out + ([energy[e, :len(ep.frames)] for e, ep in enumerate(episodes)],)


def zeta_for_rule(episodes, sigmas, rule=(), show_progress: bool = True):
    """:func:`compute_zeta` for a decision rule (``rule``: (name, value) pairs replacing the package's
    values, as :func:`detect_segments` takes them): ``(zetas, turns, energies)``, with each episode's
    motion energy only where that rule has a bridge (``bridge`` > 0; else ``energies`` is None)."""
    from selfimitate_jax import boundaries

    bridge = float(boundaries.replace_params(boundaries.default_params(), **dict(rule)).bridge) > 0
    zetas, turns, *energies = compute_zeta(episodes, sigmas, show_progress, with_energy=bridge)
    return zetas, turns, (energies[0] if energies else None)


def detect_segments(zetas: list[np.ndarray], turns: list[np.ndarray], taus,
                    rule=(), energies: list[np.ndarray] | None = None) -> list[list[list[tuple[int, int]]]]:
    """Segments per (τ, episode) from the ζ of each episode and its motion cue ``turns`` (both from
    :func:`compute_zeta`): the online boundary decision, one compiled call vmapped over τ and over the
    (padded) episodes. ``rule``: (name, value) pairs that replace the package's other decision values (a
    config's ``[segmentation]`` table). ``energies``: each episode's motion energy
    (``compute_zeta(..., with_energy=True)``), needed by a rule with a bridge (refused without it).

    Segments are read from the decision's start/end flags, not from its ``in_action`` mask: adjacent
    actions that share a boundary (the join rule) are contiguous in the mask and would merge.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries

    base = boundaries.default_params()
    if rule:
        base = boundaries.replace_params(base, **dict(rule))

    if len(turns) != len(zetas) or any(len(c) != len(z) for c, z in zip(turns, zetas)):
        raise ValueError("detect_segments needs one motion cue per episode, as long as its ζ")
    if energies is None:
        if float(base.bridge) > 0:
            raise InputError(f"bridge {float(base.bridge):g} needs the frames' motion energy "
                             "(compute_zeta(..., with_energy=True))")
        energies = [np.zeros(len(z), np.float32) for z in zetas]
    if len(energies) != len(zetas) or any(len(e) != len(z) for e, z in zip(energies, zetas)):
        raise ValueError("detect_segments needs one motion energy per episode, as long as its ζ")

    def one(tau, zeta, valid, turn, energy):
        info = boundaries.detect(zeta, valid, base._replace(tau=jnp.asarray(tau, base.tau.dtype)), turn, energy)
        return info.is_start & valid, info.is_end & valid

    program = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0, 0, 0, 0)), in_axes=(0, None, None, None, None)))
    z, valid = _pad_stack([np.asarray(z, np.float32) for z in zetas])
    cue, _ = _pad_stack([np.asarray(c, np.float32) for c in turns])
    en, _ = _pad_stack([np.asarray(e, np.float32) for e in energies])
    is_start, is_end = (np.asarray(a) for a in program(
        jnp.asarray(np.asarray(taus), dtype=base.tau.dtype), jnp.asarray(z), jnp.asarray(valid),
        jnp.asarray(cue), jnp.asarray(en)))  # (τ, E, T)

    return [[boundaries.flags_to_segments(is_start[k, e, :len(zetas[e])], is_end[k, e, :len(zetas[e])])
             for e in range(len(zetas))] for k in range(len(taus))]


def truth_segments(episodes) -> list[list[tuple[int, int]]]:
    return [[(int(s), int(e)) for s, e in zip(ep.starts, ep.ends)] for ep in episodes]


def segment_labels(segments, ep) -> list[str]:
    """Each segment's ground-truth label: the true action it overlaps most ('' if none; evaluation only)."""
    out = []
    for s, e in segments:
        overlap = np.minimum(ep.ends, e) - np.maximum(ep.starts, s) + 1
        j = int(np.argmax(overlap)) if len(overlap) else -1
        out.append(ep.labels[j] if j >= 0 and overlap[j] > 0 else "")
    return out


@dataclasses.dataclass
class SegmentTable:
    """Segments of every episode of one (σ, τ), padded to a common (num_slots, max_len)."""

    segs: np.ndarray  # (S, L, D) float32
    valid: np.ndarray  # (S, L) bool
    mask: np.ndarray  # (S,) bool
    labels: list[str]  # ground truth label of each real segment (evaluation only)
    num_samples: int
    seg_scores: dict  # mean over episodes: f1, acc_start, acc_end


def _round_up(n: int, m: int) -> int:
    return max(m, int(math.ceil(n / m)) * m)


def build_tables(episodes, segments_per_key) -> list[SegmentTable]:
    """One :class:`SegmentTable` per (σ, τ) key, all padded to the same shape (one compiled program)."""
    from selfimitate_jax.metrics import score_segments

    keyed = []
    for per_episode in segments_per_key:
        segs, labels, scores = [], [], []
        for ep, seg_list in zip(episodes, per_episode):
            seg_list = [(s, e) for s, e in seg_list if e >= s]
            sc = score_segments(seg_list, ep.starts, ep.ends)
            scores.append((sc.f1, sc.acc_start, sc.acc_end))
            labels += segment_labels(seg_list, ep)
            segs += [ep.joints[s:e + 1] for s, e in seg_list]
        keyed.append((segs, labels, np.mean(scores, axis=0)))
    num_slots = _round_up(max(len(k[0]) for k in keyed), 8)
    max_len = _round_up(max((len(x) for k in keyed for x in k[0]), default=1), 16)
    dim = episodes[0].joints.shape[1]
    tables = []
    for segs, labels, (f1, acc_s, acc_e) in keyed:
        arr = np.zeros((num_slots, max_len, dim), np.float32)
        valid = np.zeros((num_slots, max_len), bool)
        for i, x in enumerate(segs):
            arr[i, :len(x)] = x
            valid[i, :len(x)] = True
        mask = np.zeros(num_slots, bool)
        mask[:len(segs)] = True
        tables.append(SegmentTable(arr, valid, mask, labels, int(valid.sum()),
                                   {"seg_f1": float(f1), "seg_acc_start": float(acc_s), "seg_acc_end": float(acc_e)}))
    return tables


# ----------------------------------------------------------------------------------------------- learning
def learn_program(lib_cfg, num_devices: int | None = None):
    """``f(rho, gamma, table_index, segs, valid, mask) -> summary`` vmapped over grid points and jitted.

    ``segs/valid/mask`` are the stacked tables (K, S, L, D), replicated on every device; the grid
    arrays (N,) are split over the devices' ``grid`` axis (N a multiple of the device count) with
    ``shard_map``: each device learns its own slice of the grid, with no communication between devices
    (grid points are independent), which also keeps XLA's CPU runtime free of cross-device waits when
    several host devices share few cores.
    """
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    from selfimitate_jax import library

    def one(rho, gamma, k, segs, valid, mask):
        params = library.default_params(lib_cfg)._replace(rho=rho, gamma=gamma)
        state, info = library.learn_segments(lib_cfg, params, segs[k], valid[k], mask[k])
        return library.summarize(lib_cfg, params, state, info, segs[k], valid[k], mask[k])

    batched = jax.vmap(one, in_axes=(0, 0, 0, None, None, None))
    devices = jax.devices()[: num_devices or len(jax.devices())]
    mesh = Mesh(np.asarray(devices), ("grid",))
    g, r = P("grid"), P()
    program = jax.jit(jax.shard_map(batched, mesh=mesh, in_specs=(g, g, g, r, r, r), out_specs=g,
                                    check_vma=False))
    return program, len(devices), (NamedSharding(mesh, g), NamedSharding(mesh, r))


# ----------------------------------------------------------------------------------------------- driver
def _versions() -> dict:
    import jax
    import mujoco

    from selfimitate_jax import __version__

    return {"selfimitate_jax": __version__, "jax": jax.__version__, "mujoco": mujoco.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def _write_csv(path: Path, rows: list[dict]) -> None:
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r[k]) for k in COLUMNS})
    write_text(path, buf.getvalue())


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (np.integer, np.bool_)):
        return int(v)
    return v


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def package_defaults() -> dict:
    """The package defaults a sweep uses where its config is silent (Inc-KSFA, boundary rule, library).

    They are part of what a manifest must match: results made under other defaults are not resumed.
    """
    from selfimitate_jax import boundaries, ksfa, library

    def plain(nt):
        return {k: np.asarray(v).tolist() for k, v in nt._asdict().items()}

    return {"ksfa_config": dataclasses.asdict(ksfa.default_config()), "ksfa_params": plain(ksfa.default_params()),
            "boundary_params": plain(boundaries.default_params()),
            "library_config": dataclasses.asdict(library.default_config()),
            "library_params": plain(library.default_params())}


def run_digest(cfg: SweepConfig) -> str:
    """The config's digest, extended by the package defaults (:func:`package_defaults`)."""
    import hashlib

    blob = json.dumps({"config": cfg.digest(), "defaults": package_defaults()}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _prepare_out(out: Path, cfg: SweepConfig, restart: bool) -> dict:
    """Make ``out`` ready for ``cfg``: refuse (or, with ``restart``, clear) results of another config,
    and write its manifest. Returns the manifest; when a sweep of the same config is resumed it keeps
    the ``chunk`` (grid points a chunk) that sweep began with."""
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / "manifest.json"
    digest = run_digest(cfg)
    begun = None
    if manifest_path.exists():
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise InputError(f"{manifest_path} is unreadable ({err}); pass --restart to start over") from None
        if manifest.get("digest") != digest or manifest.get("version") != MANIFEST_VERSION:
            chunks = out / "chunks"
            made = (out / "results.csv").exists() or (chunks.is_dir() and any(chunks.iterdir()))
            if not restart and made:
                raise InputError(
                    f"{out} holds results of a different config or package defaults (digest "
                    f"{manifest.get('digest')}, this one {digest}); pass --restart to discard them, or "
                    f"choose another --out")
            shutil.rmtree(out / "chunks", ignore_errors=True)
            for name in ("results.csv", "meta.json", "manifest.json"):
                (out / name).unlink(missing_ok=True)
        elif restart:
            shutil.rmtree(out / "chunks", ignore_errors=True)
            (out / "results.csv").unlink(missing_ok=True)
        else:
            begun = manifest.get("chunk")
    (out / "chunks").mkdir(exist_ok=True)
    manifest = {"version": MANIFEST_VERSION, "digest": digest, "config": cfg.to_json()}
    if begun is not None:
        manifest["chunk"] = begun
    _write_manifest(out, manifest)
    return manifest


def _write_manifest(out: Path, manifest: dict) -> None:
    write_text(out / "manifest.json", json.dumps(manifest, indent=2, default=list))


def _device_memory() -> int | None:
    """Bytes of memory of the first JAX device (a GPU says; for a CPU, the machine's)."""
    import jax

    from selfimitate_jax.runtime import physical_memory_bytes

    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("bytes_limit") or (physical_memory_bytes() if jax.devices()[0].platform == "cpu" else None)


def _chunk_size(out: Path, manifest: dict, wanted: int, n: int, num_dev: int) -> int:
    """Grid points a chunk: ``wanted`` (at most the grid, a multiple of the devices) for a new sweep; a
    resumed one keeps the size it began with, as its chunk files are numbered by it (saying so when it
    differs)."""
    chunk = _round_up(min(wanted, n), num_dev)
    begun = manifest.get("chunk")
    if begun is not None and begun != chunk:
        if begun % num_dev:
            raise InputError(f"{out} began in chunks of {begun} grid points, which {num_dev} devices cannot "
                             f"share; resume it with --devices dividing {begun}, or pass --restart")
        print(f"sweep: resuming in chunks of {begun} grid points, as {out} began (not {chunk})", file=sys.stderr)
        chunk = begun
    return chunk


def _check_chunk(path: Path, grid: dict[str, np.ndarray], idx: np.ndarray) -> list[dict]:
    """The rows of a finished chunk file, which holds the grid points ``idx`` of this sweep (ρ, γ, τ, σ),
    else one line."""
    rows = _read_csv(path)
    ok = len(rows) == len(idx)
    for key in ("rho", "gamma", "tau", "sigma") if ok else ():
        got = np.asarray([float(r[key]) for r in rows])
        ok &= bool(np.allclose(got, grid[key][idx], rtol=1e-6, atol=0.0, equal_nan=True))
    if not ok:
        raise InputError(f"{path} does not hold grid points {idx[0]}–{idx[-1]} of this sweep (written in "
                         "chunks of another size, or edited); pass --restart to start over")
    return rows


def run_sweep(cfg: SweepConfig, out: str | Path, *, restart: bool = False, show_progress: bool = True,
              num_devices: int | None = None) -> Path:
    """Run (or resume) the sweep ``cfg`` into folder ``out``; returns the path of ``results.csv``."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library

    out = Path(out)
    t0 = time.perf_counter()
    for spec in episode_specs(cfg):  # an impossible order of actions is refused before --out is touched
        spec.schedule()
    manifest = _prepare_out(out, cfg, restart)
    # The grid, its chunks and their memory are known from the config: settled before any episode is made.
    from selfimitate_jax.sim.model import NUM_JOINTS

    sigmas, taus = ((float("nan"),), (float("nan"),)) if cfg.segments == "truth" else sigma_tau_axes(cfg)
    grid = grid_points(cfg.rho, cfg.gamma, taus, sigmas)
    n = len(grid["rho"])
    num_dev = len(jax.devices()[: num_devices or len(jax.devices())])  # as learn_program takes them
    chunk = _chunk_size(out, manifest, cfg.chunk_size, n, num_dev)
    lib_cfg = library.default_config(dim=NUM_JOINTS)
    library.check_memory(lib_cfg, _device_memory(), "one device's", "lower --chunk-size (or [run] chunk_size)",
                         copies=chunk // num_dev)
    num_chunks = int(math.ceil(n / chunk))
    chunk_file = lambda c: out / "chunks" / f"chunk_{c:05d}.csv"  # noqa: E731
    chunk_points = lambda c: np.arange(c * chunk, min((c + 1) * chunk, n))  # noqa: E731
    done = {c: _check_chunk(chunk_file(c), grid, chunk_points(c))
            for c in range(num_chunks) if chunk_file(c).exists()}  # the finished chunks' rows
    if "chunk" not in manifest:  # recorded once the finished chunks are known to be of this size
        _write_manifest(out, dict(manifest, chunk=chunk))
    timings = {}
    repeatable = deterministic_ops(jax.devices()[0].platform)
    if not repeatable:
        print(f"note: XLA_FLAGS lacks {DETERMINISTIC_FLAG}: on a GPU the simulation (and so every result) "
              "can differ from one run to the next; set it for repeatable sweeps", file=sys.stderr)

    episodes = load_episodes(cfg, show_progress)
    timings["episodes_s"] = time.perf_counter() - t0

    if cfg.segments == "truth":
        per_key = [truth_segments(episodes)]
    else:
        t = time.perf_counter()
        zetas, turns, energies = zeta_for_rule(episodes, sigmas, cfg.rule, show_progress)
        timings["zeta_s"] = time.perf_counter() - t
        per_key = [seg for z in zetas for seg in detect_segments(z, turns, taus, cfg.rule, energies)]
    tables = build_tables(episodes, per_key)  # key index = i_sigma * len(taus) + i_tau

    # grid order is (σ, τ, γ, ρ): the (σ, τ) table of point g is g // (|γ| |ρ|).
    key_index = np.repeat(np.arange(len(sigmas) * len(taus)), len(cfg.gamma) * len(cfg.rho))

    assert tables[0].segs.shape[-1] == lib_cfg.tgarm.dim  # the episodes' joints
    program, _, (grid_sh, rep_sh) = learn_program(lib_cfg, num_devices)
    segs = jax.device_put(jnp.asarray(np.stack([t.segs for t in tables])), rep_sh)
    valid = jax.device_put(jnp.asarray(np.stack([t.valid for t in tables])), rep_sh)
    mask = jax.device_put(jnp.asarray(np.stack([t.mask for t in tables])), rep_sh)

    if done:
        print(f"sweep: resuming in {out}: {len(done)}/{num_chunks} chunks already done", file=sys.stderr)
    # Test hook: a pause after each chunk, so a test can kill the sweep between chunks.
    throttle = float(os.environ.get("SELFIMITATE_SWEEP_THROTTLE_S", "0") or 0)
    t = time.perf_counter()
    for c in progress(range(num_chunks), desc="sweep", unit="chunk", enabled=show_progress):
        if c in done:
            continue
        idx = chunk_points(c)
        pad = np.concatenate([idx, np.full(chunk - len(idx), idx[-1])])  # pad the last chunk: one shape
        f32 = lambda x: jax.device_put(jnp.asarray(x, jnp.float32), grid_sh)  # noqa: E731
        summary = program(f32(grid["rho"][pad]), f32(grid["gamma"][pad]),
                          jax.device_put(jnp.asarray(key_index[pad], jnp.int32), grid_sh), segs, valid, mask)
        summary = jax.tree.map(np.asarray, summary)
        rows = []
        for j, g in enumerate(idx):
            table = tables[key_index[g]]
            row = {"rho": grid["rho"][g], "gamma": grid["gamma"][g], "tau": grid["tau"][g],
                   "sigma": grid["sigma"][g], "num_samples": table.num_samples,
                   "num_segments": int(table.mask.sum()), **table.seg_scores}
            row.update(library.summary_row(jax.tree.map(lambda a: a[j], summary), table.labels))
            row["compression_ratio"] = table.num_samples / max(int(row["num_nodes"]), 1)
            rows.append(row)
        _write_csv(chunk_file(c), rows)
        if throttle:
            time.sleep(throttle)
    timings["learn_s"] = time.perf_counter() - t

    rows = []
    for c in range(num_chunks):  # each as its file holds it (a finished one read once, when checked)
        rows += done[c] if c in done else _read_csv(chunk_file(c))
    if len(rows) != n:
        raise RuntimeError(f"sweep assembled {len(rows)} rows for {n} grid points")
    results = out / "results.csv"
    with atomic_path(results) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
            w.writeheader()
            w.writerows(rows)
    meta = {"versions": _versions(), "devices": [str(d) for d in jax.devices()[:num_dev]],
            "platform": jax.devices()[0].platform, "config": cfg.to_json(), "digest": cfg.digest(),
            "num_points": n, "num_chunks": num_chunks, "chunk_size": chunk,
            "segment_table_shape": list(tables[0].segs.shape), "deterministic_ops": repeatable,
            "wall_time_s": time.perf_counter() - t0,
            **timings}
    write_text(out / "meta.json", json.dumps(meta, indent=2, default=list))
    return results
