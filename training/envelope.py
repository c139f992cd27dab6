"""The safety envelope: position limits that only ever narrow (SPEC §3, §8; DESIGN §1).

The effective envelope of a rig is the **intersection** of

* the rig's hard limits — the deployment's setting (``DUET_RIG_POSITION_MIN_DEG``
  / ``_MAX_DEG``, read by the gateway and the backend alike) and, when a serial
  rig reports them, the firmware's own,
* the subject's range of motion,
* the session's position limits (and anything else that wants to narrow them).

Nothing a therapist, a subject record, a protocol, a websocket command or an
upload says can widen it: every layer enters through :func:`effective_envelope`,
which takes per terminal the largest minimum and the smallest maximum. An
empty intersection is an :class:`EnvelopeError` naming the terminal and the
layers, never a silently inverted envelope.

This module is the one definition; the gateway (``SafetyLimits``, the firmware
LIMITS frame) and the backend (subject and session validation) both import it.
Pure: no I/O, no framework. Radians inside, degrees at the edges
(``from_deg`` / ``to_deg``) with units in every key.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .schemas import ProtocolSpec

__all__ = [
    "DEFAULT_RIG_ENVELOPE",
    "DEFAULT_RIG_MAX_DEG",
    "DEFAULT_RIG_MIN_DEG",
    "Envelope",
    "EnvelopeError",
    "angles_outside",
    "effective_envelope",
    "intersect",
    "intersect_deg",
    "protocol_violations",
    "protocol_violations_deg",
]

#: The rig's hard position limits when the deployment sets none: the [LI]
#: elbow rig's mechanical range with its stops, per terminal (our choice).
#: The gateway's and the backend's settings both default to these.
DEFAULT_RIG_MIN_DEG = -30.0
DEFAULT_RIG_MAX_DEG = 150.0

_TERMINALS = (1, 2)


class EnvelopeError(ValueError):
    """Limits that share no range on a terminal, or a malformed layer.

    ``field`` names what is wrong (``theta_1``: terminal 1's bounds), so a
    caller can put it in a 422 or a websocket ``error``.
    """

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field


def _deg(x: float) -> str:
    return f"{math.degrees(x):.6g}"


@dataclass(frozen=True, slots=True)
class Envelope:
    """Per-terminal position limits, rad (terminal 1 = left handle, 2 = right).

    Each minimum lies strictly below its maximum, all finite. Build one layer
    from degrees with :meth:`from_deg`; combine layers only with :func:`intersect`.
    """

    theta_1_min_rad: float
    theta_1_max_rad: float
    theta_2_min_rad: float
    theta_2_max_rad: float

    def __post_init__(self) -> None:
        for k in _TERMINALS:
            lo, hi = self.bounds_rad(k)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise EnvelopeError(f"terminal {k}: limits must be finite", f"theta_{k}")
            if not lo < hi:
                raise EnvelopeError(
                    f"terminal {k}: minimum {_deg(lo)}° must be below maximum {_deg(hi)}°",
                    f"theta_{k}",
                )

    # ------------------------------------------------------------ build
    @classmethod
    def symmetric_deg(cls, min_deg: float, max_deg: float) -> Envelope:
        """Both terminals limited to one range given in degrees."""
        lo, hi = math.radians(min_deg), math.radians(max_deg)
        return cls(lo, hi, lo, hi)

    @classmethod
    def from_deg(cls, limits_deg: Mapping[str, float]) -> Envelope:
        """From ``theta_{1,2}_{min,max}_deg`` (the backend's PositionLimits keys).

        Every key is required: a layer that leaves a bound out would have to
        guess it, and guessing is how a limit gets widened.
        """
        values: list[float] = []
        for k in _TERMINALS:
            for b in ("min", "max"):
                key = f"theta_{k}_{b}_deg"
                if key not in limits_deg:
                    raise EnvelopeError(f"{key} is missing", key)
                raw = limits_deg[key]
                if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                    raise EnvelopeError(f"{key} must be a number of degrees, got {raw!r}", key)
                values.append(math.radians(float(raw)))
        return cls(*values)

    @classmethod
    def from_rad(cls, limits_rad: Mapping[str, float]) -> Envelope:
        """From ``theta_{1,2}_{min,max}_rad`` (``SafetyLimits`` / ``RangeOfMotion`` fields)."""
        return cls(
            *(float(limits_rad[f"theta_{k}_{b}_rad"]) for k in _TERMINALS for b in ("min", "max"))
        )

    # ------------------------------------------------------------ read
    def bounds_rad(self, terminal: int) -> tuple[float, float]:
        if terminal == 1:
            return self.theta_1_min_rad, self.theta_1_max_rad
        if terminal == 2:
            return self.theta_2_min_rad, self.theta_2_max_rad
        raise ValueError(f"terminal must be 1 or 2, got {terminal!r}")

    def to_rad(self) -> dict[str, float]:
        """``theta_{1,2}_{min,max}_rad``: keyword arguments of the gateway's SafetyLimits."""
        return {
            "theta_1_min_rad": self.theta_1_min_rad,
            "theta_1_max_rad": self.theta_1_max_rad,
            "theta_2_min_rad": self.theta_2_min_rad,
            "theta_2_max_rad": self.theta_2_max_rad,
        }

    def to_deg(self) -> dict[str, float]:
        """``theta_{1,2}_{min,max}_deg``: the backend's PositionLimits fields.

        Rounded to 1e-9°, so a value entered in degrees comes back as entered
        (the trip through radians is off by an ulp for many tenths of a degree).
        """
        return {
            k.replace("_rad", "_deg"): round(math.degrees(v), 9) for k, v in self.to_rad().items()
        }

    @property
    def common_rad(self) -> tuple[float, float]:
        """Angles both terminals may reach (mirror motion: one reference drives both).

        May be empty (min ≥ max) when the two terminals' ranges do not overlap.
        """
        return (
            max(self.theta_1_min_rad, self.theta_2_min_rad),
            min(self.theta_1_max_rad, self.theta_2_max_rad),
        )

    def within(self, outer: Envelope, tol_rad: float = 0.0) -> bool:
        """True when this envelope lies inside ``outer`` (within ``tol_rad``)."""
        return all(
            self.bounds_rad(k)[0] >= outer.bounds_rad(k)[0] - tol_rad
            and self.bounds_rad(k)[1] <= outer.bounds_rad(k)[1] + tol_rad
            for k in _TERMINALS
        )

    def widened(self, margin_rad: float, cap: Envelope | None = None) -> Envelope:
        """Wider by ``margin_rad`` each side, but never beyond ``cap`` (a backstop's hard limits).

        For the firmware backstop only, which must trip *after* the host
        supervisor: the host's envelope itself never widens.
        """
        if not (math.isfinite(margin_rad) and margin_rad >= 0.0):
            raise ValueError(f"margin_rad must be finite and ≥ 0, got {margin_rad!r}")
        wide = Envelope(
            self.theta_1_min_rad - margin_rad,
            self.theta_1_max_rad + margin_rad,
            self.theta_2_min_rad - margin_rad,
            self.theta_2_max_rad + margin_rad,
        )
        return wide if cap is None else intersect([("widened", wide), ("hard limits", cap)])

    def describe_deg(self, terminal: int) -> str:
        lo, hi = self.bounds_rad(terminal)
        return f"[{_deg(lo)}, {_deg(hi)}]°"


#: The rig's default hard limits as an envelope (both terminals).
DEFAULT_RIG_ENVELOPE = Envelope.symmetric_deg(DEFAULT_RIG_MIN_DEG, DEFAULT_RIG_MAX_DEG)


def intersect(layers: Iterable[tuple[str, Envelope | None]]) -> Envelope:
    """The intersection of named layers (None: that layer says nothing).

    Raises :class:`EnvelopeError` when no layer is given or when, on some
    terminal, the layers share no range; the message names each layer's range
    in degrees, so the person who entered the odd one can find it.
    """
    given = [(name, env) for name, env in layers if env is not None]
    if not given:
        raise EnvelopeError("no limits given: the rig's hard limits are required", "theta")
    bounds: list[float] = []
    for k in _TERMINALS:
        lo = max(env.bounds_rad(k)[0] for _, env in given)
        hi = min(env.bounds_rad(k)[1] for _, env in given)
        if not lo < hi:
            ranges = ", ".join(f"{name} {env.describe_deg(k)}" for name, env in given)
            raise EnvelopeError(
                f"terminal {k}: the limits share no range ({ranges}; "
                f"intersection [{_deg(lo)}, {_deg(hi)}]° is empty)",
                f"theta_{k}",
            )
        bounds += [lo, hi]
    return Envelope(bounds[0], bounds[1], bounds[2], bounds[3])


def intersect_deg(
    layers: Iterable[tuple[str, Mapping[str, float] | None]],
) -> dict[str, float]:
    """:func:`intersect` for layers in degrees (``theta_{1,2}_{min,max}_deg``), in degrees.

    Same rule and errors (it calls :func:`intersect`); each bound of the answer
    is exactly one of the given values, so a stored intersection is never an
    ulp wider than its layers after a trip through radians.
    """
    given = [(name, d) for name, d in layers if d is not None]
    intersect([(name, Envelope.from_deg(d)) for name, d in given])  # validates; may raise
    keys = [f"theta_{k}_{b}_deg" for k in _TERMINALS for b in ("min", "max")]
    return {
        key: (max if key.endswith("_min_deg") else min)(float(d[key]) for _, d in given)
        for key in keys
    }


def effective_envelope(
    rig: Envelope,
    *,
    firmware: Envelope | None = None,
    subject: Envelope | None = None,
    session: Envelope | None = None,
) -> Envelope:
    """The envelope a session runs in: rig ∩ firmware ∩ subject ∩ session.

    ``rig`` (the deployment's hard limits) is required, so the result can never
    be wider than the rig; the others narrow it when given.
    """
    return intersect(
        [
            ("rig limits", rig),
            ("firmware limits", firmware),
            ("subject range of motion", subject),
            ("session limits", session),
        ]
    )


def angles_outside(
    values_deg: Mapping[str, float | None],
    terminal_of: Mapping[str, int],
    envelope: Envelope,
    what: str = "the rig's hard limits",
) -> dict[str, str]:
    """Key → message for every given angle (°) outside its terminal's range in ``envelope``.

    ``terminal_of`` maps each key to check to its terminal (1 or 2); None
    values are skipped (not on record). For the backend's 422s: a subject's
    range of motion or a session's limits the rig cannot do.
    """
    bounds = envelope.to_deg()
    errors: dict[str, str] = {}
    for key, terminal in terminal_of.items():
        value = values_deg.get(key)
        if value is None:
            continue
        lo, hi = bounds[f"theta_{terminal}_min_deg"], bounds[f"theta_{terminal}_max_deg"]
        if not lo <= value <= hi:
            errors[key] = f"{value:g}° lies outside {what} [{lo:g}, {hi:g}]°"
    return errors


def protocol_violations(protocol: ProtocolSpec, envelope: Envelope) -> dict[str, str]:
    """Field path → what lies outside ``envelope``, for every task of ``protocol``.

    Mirror motion: both terminals follow one reference, so the base angle and
    every peak must fit the range both terminals share. Empty: it fits.
    """
    return protocol_violations_deg(protocol, envelope.to_deg())


def protocol_violations_deg(
    protocol: ProtocolSpec, limits_deg: Mapping[str, float]
) -> dict[str, str]:
    """:func:`protocol_violations` for limits in degrees (``theta_{1,2}_{min,max}_deg``)."""
    lo = max(limits_deg["theta_1_min_deg"], limits_deg["theta_2_min_deg"])
    hi = min(limits_deg["theta_1_max_deg"], limits_deg["theta_2_max_deg"])
    fields: dict[str, str] = {}
    for p, phase in enumerate(protocol.phases):
        for t, task in enumerate(phase.tasks):
            where = f"phases.{p}.tasks.{t}"
            if not lo < hi:
                fields[where] = (
                    f"the terminals share no range ([{limits_deg['theta_1_min_deg']:.6g}, "
                    f"{limits_deg['theta_1_max_deg']:.6g}]° and "
                    f"[{limits_deg['theta_2_min_deg']:.6g}, {limits_deg['theta_2_max_deg']:.6g}]°)"
                )
                continue
            bad = task.rom_violations(lo, hi)
            if bad:
                fields[where] = (
                    f"{', '.join(b + '°' for b in bad)} outside the envelope [{lo:.6g}, {hi:.6g}]°"
                )
    return fields
