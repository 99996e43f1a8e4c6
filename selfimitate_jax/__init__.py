"""selfimitate-jax: online action segmentation and incremental imitation learning, in JAX.

The stages, one module each (data flows one way):

- :mod:`selfimitate_jax.sim` — DARwIn-OP demonstrations in MJX, observer frames rendered by MuJoCo;
- :mod:`selfimitate_jax.ksfa` — Inc-KSFA online segmentation of the frame stream (paper §3); the
  start/end rule on its ζ in :mod:`selfimitate_jax.boundaries`, both one frame at a time in
  :mod:`selfimitate_jax.segmenter`, on a camera's frames as they come in :mod:`selfimitate_jax.live`;
- :mod:`selfimitate_jax.tgarm`, :mod:`selfimitate_jax.hmm` — TGARM and TGAR-HMM (paper §4), a bank of
  them learned segment by segment in :mod:`selfimitate_jax.library`;
- :mod:`selfimitate_jax.imitate` — the observer recognises a demonstrated action and performs its model in
  MJX; :mod:`selfimitate_jax.play` — a library's models played as learned (a robot's joint log);
- :mod:`selfimitate_jax.sweep` — batched grids over vigilance ρ, initial covariance γ, threshold τ, width σ.

Importing the package does no JAX work and no file I/O.
"""

__version__ = "0.1.0"
