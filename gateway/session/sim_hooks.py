"""Tell the simulator's limbs what task it is doing (the real rig needs no hooks)."""

from __future__ import annotations

from gateway.rig.sim.interactive import InteractiveLimb
from gateway.rig.sim.subject import VirtualSubject
from gateway.rig.sim.switch import DriverSwitch
from gateway.session.runner import TaskHooks
from training.protocol import Step
from training.reference import Reference

__all__ = ["InteractiveHooks", "SwitchHooks", "VirtualSubjectHooks"]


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


class InteractiveHooks:
    """The interactive limb plays the step's roles (mode, direction, pattern)."""

    def __init__(self, limb: InteractiveLimb) -> None:
        self.limb = limb

    def on_prepare(self, step: Step, start_rad: float) -> None:
        # The person at the browser brings the handles there (the runner's
        # "align" event says where), as the therapist does on the real rig.
        pass

    def on_task_start(self, step: Step, reference: Reference) -> None:
        self.limb.set_mode(step.mode, step.direction, step.pattern)

    def on_task_end(self, step: Step) -> None:
        pass


class SwitchHooks:
    """The hooks of whichever driver the switch has now; both learn every task."""

    def __init__(self, switch: DriverSwitch) -> None:
        self.switch = switch
        self.subject_hooks: TaskHooks = VirtualSubjectHooks(switch.subject)
        self.browser_hooks: TaskHooks = InteractiveHooks(switch.interactive)

    def _hooks(self) -> TaskHooks:
        return self.browser_hooks if self.switch.browser else self.subject_hooks

    def on_prepare(self, step: Step, start_rad: float) -> None:
        self._hooks().on_prepare(step, start_rad)

    def on_task_start(self, step: Step, reference: Reference) -> None:
        # Both learn the task: switching driver mid-task stays consistent.
        self.browser_hooks.on_task_start(step, reference)
        self.subject_hooks.on_task_start(step, reference)

    def on_task_end(self, step: Step) -> None:
        self.browser_hooks.on_task_end(step)
        self.subject_hooks.on_task_end(step)
