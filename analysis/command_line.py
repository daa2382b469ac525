"""The KEY=VALUE command lines of the make targets that take options (`make calibrate ROCK=granite`)."""
from __future__ import annotations


def key_values(argv, error=ValueError) -> dict:
    """``KEY=VALUE`` arguments as {KEY (upper case): VALUE}; an empty value counts as not given (make
    passes every variable, set or not); anything else raises ``error``."""
    opts = {}
    for arg in argv:
        if "=" not in arg:
            raise error(f"expected KEY=VALUE, got {arg!r}")
        key, value = arg.split("=", 1)
        if value != "":
            opts[key.upper()] = value
    return opts
