"""One control cycle, as plain calls on the pure core: sample -> control -> supervise -> command.

:meth:`ControlCycle.step` takes what one Sync brought back (:class:`~sea_hil.host.link.Exchange`)
and what the host knows of the rig's health (:class:`Health`), runs the safety controller and
the supervisor, and returns their output; :meth:`ControlCycle.command` builds the AmpCommand
that follows from the decision (building it apart from sending it, so it is tested without a
bus).  No bus, clock or log in here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

from sea_hil.config.model import Config
from sea_hil.control.controller import ControlOutput, SafetyController, Sample
from sea_hil.control.reference import REGULATION, Reference
from sea_hil.host.transport import Exchange, Health
from sea_hil.protocol.frames import AmpCommand, AmpFault, AmpState, AmpStatus, EncoderFeedback
from sea_hil.protocol.units import CountUnwrapper, EncoderScale
from sea_hil.safety.supervisor import Decision, Observation, Reason, State, Supervisor

if TYPE_CHECKING:
    from sea_hil.host.policy import PolicyRunner


class SupervisorRecord(NamedTuple):
    """Supervisor state for the log (/safety/supervisor)."""

    t: float
    state: str
    reason_code: int
    reason: str
    reason_text: str
    stop_category: int | None  # None while no stop is in progress
    changed: bool


class ControlCycle:
    """The pure core of one axis: unwrapping, safety controller, supervisor, command."""

    def __init__(self, config: Config, supervisor: Supervisor, counts_modulo: int, rejected_modulo: int,
                 reference: Callable[[float], Reference] | None = None) -> None:
        self.config = config
        self.controller = SafetyController(config)
        self.supervisor = supervisor
        self.scale = EncoderScale.from_rig(config.rig)
        self.reference = reference or (lambda t: REGULATION)
        self.motor = CountUnwrapper(counts_modulo)
        self.load = CountUnwrapper(counts_modulo)
        self._rejected_modulo = rejected_modulo
        self._rejected_baseline = 0
        self._last_t: float | None = None  # s, the previous cycle's sample instant (its interval)
        #: a user's policy (sea_hil.host.policy), called while RUNNING; None = the reference
        self.policy: PolicyRunner | None = None
        self._last_output: ControlOutput | None = None

    def take_counts(self, fb: EncoderFeedback) -> tuple[int, int]:
        """Unwrapped (motor, load) counts of a fresh sample (also during bring-up)."""
        return self.motor.update(fb.motor_counts), self.load.update(fb.load_counts)

    def set_rejected_baseline(self, rejected_commands: int) -> None:
        """AmpStatus.RejectedCommands at the start of the run (new rejections stop the run)."""
        self._rejected_baseline = rejected_commands

    def step(self, t: float, t_bringup: float, exchange: Exchange, health: Health, decision: Decision,
             overrun: bool, latency: float) -> tuple[ControlOutput, Decision]:
        """Controller and supervisor for one cycle.

        ``t``: the sample instant in s since the loop started (the reference trajectory's time);
        ``t_bringup``: the same instant in the supervisor's time base (s since bring-up started);
        ``decision``: the previous cycle's (it says whether this one runs the category-1 stop);
        ``latency``: s after its sample at which the previous command took effect.
        """
        fb, st = exchange.feedback, exchange.status
        if fb is not None:
            motor, load = self.take_counts(fb)
        else:
            motor, load = self.motor.value, self.load.value
        sample = Sample(t=t, motor_counts=motor, load_counts=load, valid=fb is not None,
                        reference=self.reference(t), latency=latency,
                        round_trip=exchange.round_trip if fb is not None else 0.0)
        late, fault, end = False, "", ""
        if self.policy is None:
            output = self.controller.step(sample, stop=decision.dissipative_stop)
        else:
            output, late, fault, end = self._policy_step(sample, exchange.cycle, decision)
        rejected_delta = 0
        if st is not None:
            rejected_delta = (st.rejected_commands - self._rejected_baseline) % self._rejected_modulo
            self._rejected_baseline = st.rejected_commands
        obs = Observation(
            t=t_bringup, feedback_ok=fb is not None,
            encoder_error=fb is not None and (fb.motor_error or fb.load_error),
            q=self.scale.q(load), theta=self.scale.theta(motor), tau=output.tau,
            tau_m_applied=output.tau_m_applied,
            heartbeat_age=health.heartbeat_age, heartbeat_node=health.heartbeat_node,
            node_problem=health.node_problem, duplicate_node=health.duplicate_node,
            error_frames=health.error_frames,
            bus_passive=health.bus_passive,
            amp_fault=st is not None and st.state is AmpState.FAULT,
            amp_detail=_amp_detail(st) if st is not None and st.state is not AmpState.ENABLED else "",
            encoder_detail=(_encoder_detail(fb) if fb is not None and (fb.motor_error or fb.load_error)
                            else ""),
            amp_enabled=st is None or st.state is AmpState.ENABLED,
            amp_status_ok=st is not None,
            rejected_commands_delta=rejected_delta,
            emergency=health.emergency, bus_error=health.bus_error,
            overrun=overrun or late, E_p=output.E_p, P_act=output.P_act, delivered=output.delivered,
            available=output.available, load_energy=output.load_energy, guarded=output.guarded,
            unloaded=output.unloaded,
            power_excess=0.0 if math.isnan(output.power_excess) else output.power_excess,
            active=output.active,
            stalled=health.stalled,
            latency=latency, interval=t - self._last_t if self._last_t is not None else 0.0,
            balance=output.balance,
            balance_tolerance=self.controller.monitor.tolerance() if output.active else 0.0)
        self._last_t = t
        decision = self.supervisor.step(obs)
        if fault or (end and decision.state is State.RUNNING):  # the policy's error or end
            stop = self.supervisor.trip(t_bringup, Reason.EXCEPTION if fault else Reason.END_OF_RUN,
                                        fault or end)
            decision = stop if stop.changed else decision
        return output, decision

    def _policy_step(self, sample: Sample, cycle: int,
                     decision: Decision) -> tuple[ControlOutput, bool, str, str]:
        """Estimate, the policy's request (while RUNNING; a stop overrides it), command."""
        controller, runner = self.controller, self.policy
        assert runner is not None
        est = controller.estimate(sample)
        request, late, fault, end = None, False, "", ""
        if decision.state is State.RUNNING:
            state = runner.state(sample.t, cycle, est, sample.valid, self._last_output, decision.state.value)
            request, late, fault, end = runner(state)
        output = self._last_output = controller.control(sample, est, request, stop=decision.dissipative_stop,
                                                        guarded=True)
        return output, late, fault, end

    def command(self, decision: Decision, output: ControlOutput | None, cycle: int) -> AmpCommand:
        """The AmpCommand that answers Sync ``cycle``: the current, or a disable when torque is off
        (the controller is told: its estimator then takes the flywheel torque as zero)."""
        if decision.torque_enabled and output is not None:
            return AmpCommand(current=output.current, enable=True, sync_echo=cycle)
        self.controller.torque_off()
        return AmpCommand(current=0.0, enable=False, sync_echo=cycle)

    def record(self, t: float, changed: bool) -> SupervisorRecord:
        """The supervisor's state for the log; ``t`` in s since bring-up."""
        sup = self.supervisor
        return SupervisorRecord(t=t, state=sup.state.value, reason_code=int(sup.reason),
                                reason=sup.reason.name, reason_text=sup.text,
                                stop_category=sup.stop_category, changed=changed)


def _amp_detail(st: AmpStatus) -> str:
    """``"state FAULT, latched OVERCURRENT, 10.20 A, 23.9 V"``: what an AmpStatus said."""
    faults = [f.name for f in AmpFault if f and f in st.faults and f.name]
    latched = f", latched {'|'.join(faults)}" if faults else ""
    return f"state {st.state.name}{latched}, measured current {st.current:.2f} A, bus {st.bus_voltage:.1f} V"


def _encoder_detail(fb: EncoderFeedback) -> str:
    """Which encoder the board flagged."""
    which = [name for name, bad in (("motor", fb.motor_error), ("load", fb.load_error)) if bad]
    return f"{' and '.join(which)} encoder flagged"

