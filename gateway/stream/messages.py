"""The gateway's side of the websocket schema: the message models live in
:mod:`contracts.ws` (one definition for gateway and front end); this module adds
the hot-path writer of ``samples`` batches, which works on numpy arrays.

- ``samples`` batches are the hot path (≥ 50 Hz, every 1 kHz sample):
  :func:`encode_samples` writes them from plain lists or numpy arrays with one
  ``json.dumps`` call, never building a pydantic object per sample. The
  :class:`contracts.ws.SamplesMessage` model documents the shape and validates
  it in tests.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

__all__ = ["Column", "OptionalColumn", "encode_samples"]


# --------------------------------------------------------------------------


def _column(values: Iterable[float | None] | npt.NDArray[Any], decimals: int) -> list[float | None]:
    # One conversion for lists and arrays alike: None becomes NaN here, then
    # rounding happens in C. Non-finite values become None (JSON null);
    # v - v == 0.0 holds for finite floats only.
    arr = np.round(np.asarray(values, dtype=np.float64), decimals)
    if bool(np.isfinite(arr).all()):
        out: list[float | None] = arr.tolist()
        return out
    return [v if v - v == 0.0 else None for v in arr.tolist()]


#: A channel: a list (or other sequence) of floats, or a 1-D numpy array;
#: None or a non-finite value is sent as null (not allowed in ``t``).
Column: TypeAlias = Sequence[float | None] | npt.NDArray[Any]
#: A reference channel may also hold None, or be None altogether.
OptionalColumn: TypeAlias = Sequence[float | None] | npt.NDArray[Any] | None


def encode_samples(
    seq: int,
    t: Column,
    theta_1: Column,
    theta_2: Column,
    theta_ref: OptionalColumn,
    theta_upper: OptionalColumn,
    theta_lower: OptionalColumn,
    omega_1: Column,
    omega_2: Column,
    duty: Column,
    dropped: int = 0,
    *,
    decimals: int = 4,
    t_decimals: int = 6,
) -> str:
    """Serialise one ``samples`` batch from lists or numpy arrays (degrees,
    °/s, s). Non-finite values become null (a reference channel of NaN or
    None means "no reference loaded"); ``t`` must be finite. Values are
    rounded to ``decimals`` places (``t`` to ``t_decimals``).
    Raises ValueError if the channels differ in length or ``t`` is not finite.
    """
    n = len(t)
    tt = _column(t, t_decimals)
    if None in tt:
        raise ValueError("t must be finite")
    cols: dict[str, Any] = {"type": "samples", "seq": seq, "t": tt}
    for name, col in (
        ("theta_1", theta_1),
        ("theta_2", theta_2),
        ("theta_ref", theta_ref),
        ("theta_upper", theta_upper),
        ("theta_lower", theta_lower),
        ("omega_1", omega_1),
        ("omega_2", omega_2),
        ("duty", duty),
    ):
        if col is None:
            cols[name] = [None] * n
            continue
        if len(col) != n:
            raise ValueError(f"{name} has {len(col)} samples, t has {n}")
        cols[name] = _column(col, decimals)
    cols["dropped"] = dropped
    # allow_nan=False: the guarantee that no NaN/Infinity reaches a browser.
    return json.dumps(cols, allow_nan=False, separators=(",", ":"))
