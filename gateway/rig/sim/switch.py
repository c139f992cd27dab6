"""Who drives the simulated limbs: the virtual subject, or the browser.

``--interactive`` starts with the browser; otherwise the virtual subject
drives until a ``limb_input`` (or ``set_driver``) hands the limb over. Both
hand-overs are bumpless: the interactive limb starts from where the handles
are and how fast they move; handed back, the virtual subject starts from the
browser's commanded state (angle, velocity, drive torque) and blends onto its
own plan at bounded acceleration (issue 12: jumping back tripped the
acceleration limit).
"""

from __future__ import annotations

from typing import Literal

from gateway.rig.sim.interactive import InteractiveLimb
from gateway.rig.sim.subject import HandleState, VirtualSubject
from gateway.stream.limbslot import LimbSlot

__all__ = ["DriverSwitch"]


class DriverSwitch:
    """The simulator's limb torque source: one of two drivers, swapped in one bool."""

    def __init__(
        self, subject: VirtualSubject, interactive: InteractiveLimb, browser: bool
    ) -> None:
        self.subject = subject
        self.interactive = interactive
        self.browser = browser  # read by the tick thread: a plain bool swap

    @property
    def driver(self) -> Literal["virtual", "browser"]:
        return "browser" if self.browser else "virtual"

    def torques(self, t_s: float, state: HandleState) -> tuple[float, float]:
        result: tuple[float, float]
        if self.browser:
            self.subject.note_time(t_s)  # the subject's task clock runs on
            result = self.interactive.torques(t_s, state)
        else:
            result = self.subject.torques(t_s, state)
        return result

    def use_browser(self, on: bool) -> bool:
        """Switch; returns True when it changed."""
        if on == self.browser:
            return False
        if on:
            self.interactive.rebase(self.subject.breakdown.drive_nm)
        else:
            self.subject.rebase(*self.interactive.handover_state())
        self.browser = on
        return True

    def set_input(
        self, *, position_rad: float | None = None, velocity_rad_s: float | None = None
    ) -> None:
        """The browser's input (any thread): it takes the limb over if it had not."""
        self.use_browser(True)
        self.interactive.set_input(position_rad=position_rad, velocity_rad_s=velocity_rad_s)

    def attach_slot(self, slot: LimbSlot) -> None:
        self.interactive.attach_slot(slot)

    def set_mode(self, mode: object, direction: object, pattern: object) -> None:
        self.interactive.set_mode(mode, direction, pattern)

    def recast(self, mode: object, direction: object, pattern: object) -> None:
        """New roles that start from where the handles are now (a range-of-motion
        check begins or ends): the browser's old target would otherwise pull the
        handles towards an angle meant for other roles."""
        self.interactive.set_mode(mode, direction, pattern)
        self.interactive.rebase()
