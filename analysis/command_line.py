"""The KEY=VALUE command lines of the make targets that take options (`make calibrate ROCK=granite`)."""
from __future__ import annotations

import os

# exit status of a command stopped by FINISH_BY with work left (not a failure: the same command resumes)
DEADLINE_EXIT = 3
# make turns every failing status into 2; a caller that must tell such a stop from a failure through
# make (`make study`) names a file here, and the command stopped by FINISH_BY creates it
DEADLINE_MARK = "FJM_DEADLINE_MARK"


def stopped_for_deadline() -> int:
    """DEADLINE_EXIT, after creating the file DEADLINE_MARK names (if it is set)."""
    mark = os.environ.get(DEADLINE_MARK)
    if mark:
        with open(mark, "w") as f:
            f.write(f"{os.getpid()}\n")
    return DEADLINE_EXIT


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


def flag(opts: dict, key: str, error=ValueError) -> bool:
    """``opts[key]`` as an on/off switch: 1 is on, 0 or absent off; anything else raises ``error``
    naming the option."""
    value = opts.get(key, "0")
    if value not in ("", "0", "1"):
        raise error(f"{key}={value}: must be 0 or 1")
    return value == "1"


def integer(opts: dict, key: str, default: int, low: int, error=ValueError) -> int:
    """``opts[key]`` (else ``default``) as an integer of at least ``low``; anything else raises
    ``error`` naming the option and its range."""
    try:
        value = int(opts.get(key, default))
    except ValueError:
        raise error(f"{key}={opts[key]!r} is not an integer (at least {low})") from None
    if value < low:
        raise error(f"{key}={value} is out of range: at least {low}")
    return value
