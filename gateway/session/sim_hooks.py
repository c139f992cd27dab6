"""Tell the simulator's virtual subject what task it is doing (the real rig needs no hooks)."""

from __future__ import annotations

from gateway.rig.sim.subject import VirtualSubject
from training.protocol import Step
from training.reference import Reference

__all__ = ["VirtualSubjectHooks"]


class VirtualSubjectHooks:
    def __init__(self, subject: VirtualSubject) -> None:
        self.subject = subject

    def on_prepare(self, step: Step, start_rad: float) -> None:
        # Both limbs hold the start angle until the task begins: the handles
        # come together there before the loop closes.
        self.subject.hold_posture(start_rad)

    def on_task_start(self, step: Step, reference: Reference) -> None:
        # Called just before StartTask is queued: the subject's t = 0 is its next tick.
        self.subject.set_task(reference, step.mode, step.direction, step.pattern)

    def on_task_end(self, step: Step) -> None:
        self.subject.end_task()
