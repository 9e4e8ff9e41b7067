"""A user's policy on the control thread: called once per cycle, timed, checked, never trusted.

:class:`PolicyRunner` is the shell around ``policy(state, t)`` (docs/api.md).  Per cycle it
builds the immutable :class:`~sea_hil.control.command.RigState`, calls the policy, measures the
call with ``perf_counter`` and checks the return value
(:func:`~sea_hil.control.command.freeze_request`).  It answers the cycle with the request to
use and what the supervisor must hear:

* a valid request within the time budget (``supervisor.policy.budget`` x period): used;
* ``None``: the last accepted request is held (:func:`~sea_hil.control.command.held`);
* an exception or an invalid return (wrong type, NaN, negative K/D): the last accepted request is
  held and the error counted; more than ``supervisor.policy.max_errors`` in a row -> a
  category-0 stop with reason EXCEPTION and a text that names the error and the cycle;
* a call slower than the budget: its result is discarded (it never reaches the amplifier), the
  last request held, and the cycle counts as a loop overrun (``max_consecutive_overruns`` in a
  row: the supervisor's category-1 stop LOOP_OVERRUN).  The clock is the caller's ``perf``:
  :func:`sea_hil.open_rig` uses ``perf_counter`` in real time and the control thread's CPU time
  (``thread_time``) in lockstep, so a lockstep run's numbers change only for a policy that really
  computes that long, never because the machine pre-empted it;
* :class:`~sea_hil.control.command.End`: the run ends normally (END_OF_RUN).

No string is formatted and nothing is written on the normal path; records the policy logs go to
the log queue like the driver's.
"""

from __future__ import annotations

import math
import threading
import time
from array import array
from collections.abc import Callable
from typing import Any

from sea_hil.config.model import Config, SafetyMode
from sea_hil.control.command import End, Request, RequestError, RigState, freeze_request, held
from sea_hil.control.controller import ControlOutput, Estimate, SafetyController

#: a policy: ``policy(state, t) -> Reference | Impedance | Torque | End | None``
Policy = Callable[[RigState, float], Any]


class PolicyRunner:
    """See the module docstring; one per run."""

    def __init__(self, policy: Policy, config: Config, controller: SafetyController,
                 perf: Callable[[], float] = time.perf_counter) -> None:
        if not callable(policy):
            raise TypeError(f"policy must be callable as policy(state, t), got {type(policy).__name__}")
        self.policy = policy
        self.period = config.rig.period
        self.budget = config.supervisor.policy.budget * self.period  # s
        self.max_errors = config.supervisor.policy.max_errors
        self.perf = perf
        safety = config.controller.safety
        self._modulation = safety.modulation.value
        self._K_max = controller.impedance.K_max
        self._D_max = controller.impedance.D_max
        self._tau_max = controller.filter.tau_max
        modulated = safety.modulation is not SafetyMode.OFF
        self._energy_max = safety.energy_max if modulated else math.nan
        self._power_max = safety.power_max if modulated else math.nan
        self.last: Request | None = None  # the request held (None: the scenario's reference)
        self.calls = 0
        self.errors = 0  # exceptions and invalid returns, in total
        self.consecutive = 0
        self.slow = 0  # calls over the budget (results discarded)
        self.holds = 0  # cycles that held the last request (None, an error or a slow call)
        self.first_error = ""
        self.ended = ""
        self.times = array("d")  # s per call (perf_counter)
        #: the thread (get_ident) inside ``policy(state, t)`` right now, None between calls: the
        #: API refuses run() and close() from inside the policy
        self.calling: int | None = None

    def inside(self) -> bool:
        """True when called from inside ``policy(state, t)`` (on the control thread, during a call)."""
        return self.calling is not None and self.calling == threading.get_ident()

    def state(self, t: float, cycle: int, est: Estimate, valid: bool, last: ControlOutput | None,
              supervisor: str) -> RigState:
        """The policy's view of this cycle (``last``: the previous cycle's output)."""
        if last is None:
            K = D = E_p = q_ref = tau_ref = 0.0
            e_lim = p_lim = False
            mode = ""
        else:
            K, D, E_p, q_ref, tau_ref = last.K, last.D, last.E_p, last.q_ref, last.tau_ref
            e_lim, p_lim, mode = last.energy_limited, last.power_limited, last.mode
        return RigState(
            t=t, cycle=cycle, q=est.q, q_dot=est.q_dot, q_ddot=est.q_ddot, theta=est.theta,
            theta_dot=est.theta_dot, tau=est.tau, tau_dot=est.tau_dot, P_act=est.tau * est.q_dot,
            valid=valid, K=K, D=D, E_p=E_p, q_ref=q_ref, tau_ref=tau_ref, energy_limited=e_lim,
            power_limited=p_lim, mode=mode, energy_max=self._energy_max, power_max=self._power_max,
            modulation=self._modulation, K_max=self._K_max, D_max=self._D_max, tau_max=self._tau_max,
            supervisor=supervisor, period=self.period, budget=self.budget)

    def __call__(self, state: RigState) -> tuple[Request | None, bool, str, str]:
        """(request to use, slow, fault, end) for one cycle: ``slow`` counts as an overrun, a
        non-empty ``fault`` is the text of a category-0 stop, ``end`` that of a normal end."""
        self.calls += 1
        perf = self.perf
        problem = ""
        t0 = perf()
        value: Request | End | None = None
        self.calling = threading.get_ident()
        try:
            value = freeze_request(self.policy(state, state.t))  # the user's object is not read again
        except RequestError as exc:
            problem = f"policy returned {exc} (t = {state.t:.3f} s, cycle {state.cycle})"
        except Exception as exc:  # the user's code: never past this point
            problem = f"policy raised {_describe_error(exc)} (t = {state.t:.3f} s, cycle {state.cycle})"
        finally:
            self.calling = None
        elapsed = perf() - t0
        self.times.append(elapsed)
        if problem:
            self.errors += 1
            self.consecutive += 1
            self.holds += 1
            if not self.first_error:
                self.first_error = problem
            return self.last, False, problem if self.consecutive > self.max_errors else "", ""
        self.consecutive = 0
        if elapsed > self.budget:
            self.slow += 1
            self.holds += 1
            return self.last, True, "", ""
        if value is None:
            self.holds += 1
            return self.last, False, "", ""
        if isinstance(value, End):
            self.ended = value.text or "the policy ended the run"
            return self.last, False, "", self.ended
        self.last = held(value)
        return value, False, "", ""


def _describe_error(exc: BaseException) -> str:
    """``repr`` of a user's exception, or its type when even that fails (a hostile ``__repr__``)."""
    try:
        text = repr(exc)
        return str.__str__(text) if isinstance(text, str) else type(exc).__name__
    except Exception:
        return type(exc).__name__
