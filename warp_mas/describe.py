"""Short text for the objects a user prints: sizes, shapes and value ranges (the ``__repr__``s
of ``Scene``, ``Result``, ``Blackboard`` and ``ExrData``)."""

from __future__ import annotations

import numpy as np


def nbytes_text(n: int) -> str:
    """``1536`` -> ``"1.5 KiB"``."""
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{int(value)} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def shape_text(shape) -> str:
    """``(64, 96)`` -> ``"64x96"``."""
    return "x".join(str(int(n)) for n in shape)


def range_text(array) -> str:
    """``"min..max"`` of a float array (``"empty"`` without elements; NaNs are skipped)."""
    a = np.asarray(array)
    if a.size == 0:
        return "empty"
    with np.errstate(invalid="ignore"):
        lo, hi = np.nanmin(a), np.nanmax(a)
    return f"{lo:.4g}..{hi:.4g}"


def plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def arrays_nbytes(*arrays) -> int:
    """Bytes held by the distinct buffers among ``arrays`` (None skipped, shared buffers once)."""
    seen, total = set(), 0
    for a in arrays:
        if a is None:
            continue
        base = a
        while getattr(base, "base", None) is not None and isinstance(base.base, np.ndarray):
            base = base.base
        if id(base) not in seen:
            seen.add(id(base))
            total += int(base.nbytes)
    return total
