"""Reductions over a whole ``vmap`` batch, for branch decisions that must stay branches.

Under ``jax.vmap`` a ``lax.cond`` with a batched predicate becomes a select that runs both branches for
every member. :func:`any_in_batch` and :func:`max_in_batch` reduce over the batch as well (they are
``custom_vmap`` functions whose result is unbatched), so a ``lax.cond``/``lax.switch`` on them keeps
running one branch. This is only correct for branches whose result, for a member that does not need the
branch taken, equals the other branch's (e.g. an exact fallback that leaves rows not needing it alone,
or a padded step that leaves a member's carry unchanged either way): then a member's result never
depends on the rest of the batch.

:func:`broadcast_together` makes the fields of a parameter grid one shape, so ``vmap`` maps them all;
:func:`check_params` checks their values before they become arrays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from selfimitate_jax.errors import InputError

__all__ = ["any_in_batch", "max_in_batch", "any_each_in_batch", "broadcast_together", "check_params", "is_whole"]


def broadcast_together(arrays) -> list:
    """``arrays`` broadcast to their one common shape: the fields of a parameters tuple of which some are
    a grid (a leading axis) and the rest scalars, so that ``jax.vmap`` maps every field."""
    shape = jnp.broadcast_shapes(*(jnp.shape(a) for a in arrays))
    return [jnp.broadcast_to(a, shape) for a in arrays]


def check_params(checks) -> None:
    """Each ``(name, value, ok, bounds)`` of ``checks``: ``value`` (a number or an array of them: a grid)
    finite, and ``ok`` (of it as a float64 NumPy array) true everywhere, else an :class:`InputError`
    "``name`` must be ``bounds``, got ``value``". A NaN fails every ``ok`` (its comparisons are false).
    Traced values (a ``make_params`` called inside ``jit`` or ``vmap``) cannot be read and are not
    checked."""
    for name, value, ok, bounds in checks:
        try:
            a = np.asarray(value, np.float64)
        except jax.errors.TracerArrayConversionError:
            continue
        if not (np.all(np.isfinite(a)) and np.all(ok(a))):
            raise InputError(f"{name} must be {bounds}, got {value!r}")


def is_whole(a: np.ndarray) -> np.ndarray:
    """Where ``a`` holds whole numbers (a frame count given as 6.0 is 6; 2.5 is not one)."""
    return a == np.round(a)


def _over_whole_batch(reduce, name: str, doc: str):
    """``reduce`` as a ``custom_vmap`` function whose batched form reduces over the batch too and returns
    an unbatched result."""

    def fn(x: Array) -> Array:
        return reduce(x)

    fn.__name__ = fn.__qualname__ = name
    fn.__doc__ = doc
    wrapped = jax.custom_batching.custom_vmap(fn)

    @wrapped.def_vmap
    def _vmap(axis_size, in_batched, x):
        del axis_size, in_batched
        return wrapped(x), False

    return wrapped


any_in_batch = _over_whole_batch(
    jnp.any, "any_in_batch",
    """``jnp.any(x)``; under ``vmap`` the any over the whole batch, unbatched, so that a ``lax.cond`` on it
    stays a branch (a batched predicate would run both branches for every member). Only for branches
    whose result for a member that does not need them equals the other branch's.""")

max_in_batch = _over_whole_batch(
    jnp.max, "max_in_batch",
    """``jnp.max(x)``; under ``vmap`` the max over the whole batch, unbatched (as :func:`any_in_batch`).""")


@jax.custom_batching.custom_vmap
def any_each_in_batch(x: Array) -> Array:
    """``x`` (bool) as is; under ``vmap`` the element-wise any over the batch, unbatched."""
    return x


@any_each_in_batch.def_vmap
def _any_each_in_batch_vmap(axis_size, in_batched, x):
    del axis_size
    if in_batched[0]:
        x = jnp.any(x, axis=0)
    return any_each_in_batch(x), False
