"""Errors a user can cause and fix: the CLI prints them as one line and exits with status 2."""

import numbers


class InputError(ValueError):
    """Bad input from the user (a flag, a file, a config value).

    The message names the bad value and, where there is a short list of valid ones, lists them.
    """


def check_whole(what: str, **sizes) -> None:
    """Each of ``sizes`` a whole number (an int or a NumPy integer; not a bool, nor a float such as 8.0),
    else an :class:`InputError` "``what`` ``name`` must be a whole number": a static size (a buffer's
    slots, an array's shape) that reached ``jnp.zeros`` as a float failed there with a shape error."""
    for name, value in sizes.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise InputError(f"{what}{name} must be a whole number, got {value!r}")
