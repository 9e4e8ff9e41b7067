"""The public Python API: your own experiment on the rig, behind sea-hil's safety layer.

::

    import sea_hil
    from sea_hil import Reference

    with sea_hil.open_rig(log="runs/mine.mcap") as rig:          # the built-in virtual rig
        rig.run(lambda state, t: Reference(q=0.5), duration=2.0)
    print(rig.summary())

:func:`open_rig` opens a rig (the built-in virtual rig when no bus is given, or the rig on a
python-can bus) and brings it up; :meth:`Rig.run` calls ``policy(state, t)`` once per control
cycle with an immutable :class:`~sea_hil.control.command.RigState`, and turns its answer -- a
:class:`~sea_hil.control.reference.Reference`, an :class:`~sea_hil.control.command.Impedance`,
a :class:`~sea_hil.control.command.Torque`, ``None`` (hold) or
:class:`~sea_hil.control.command.End` -- into the command through the paper's energy and power
limits, with the supervisor, the watchdogs and the plausibility checks always in the loop
(:mod:`sea_hil.host.policy`).  Leaving the ``with`` block, also on any exception, shuts the rig
down in the guaranteed order (amplifier disabled, threads stopped, log closed, buses closed), the
same code as ``sea-hil run`` (:class:`sea_hil.session.Session`).  docs/api.md is the reference.

This module is a thin shell: what decides torque or limits lives in ``sea_hil/control``.
"""

from __future__ import annotations

import gc
import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sea_hil.config.laws import LAWS
from sea_hil.config.loading import load_config, load_scenario, profile_overrides, scenario_from_mapping
from sea_hil.config.model import Config
from sea_hil.config.scenario import Scenario
from sea_hil.control.controller import ControlOutput
from sea_hil.errors import BringupError, ConfigError
from sea_hil.host.bus import BusSpec
from sea_hil.host.policy import Policy, PolicyRunner
from sea_hil.host.signals import StopRequest
from sea_hil.host.stats import RunSummary, percentiles
from sea_hil.log.user import UserTopic, user_topic
from sea_hil.resources import CONFIG_DIR
from sea_hil.rig.plant import Truth
from sea_hil.session import RunOptions, Session

#: ``modulation=`` of :func:`open_rig` (and ``sea-hil run --safety``): :data:`sea_hil.config.laws.LAWS`
MODULATIONS = LAWS

#: the world of :func:`open_rig` without a scenario: a free load at rest, no hand, wall or fault
FREE_WORLD: dict[str, Any] = {"description": "a free load at rest (the API's default world)",
                              "duration": 3600.0, "initial_state": {"q": 0.0}}


@dataclass(frozen=True)
class Summary:
    """A run's numbers (SI units); :meth:`Rig.summary`.

    Measured by the host: ``peak_E_p`` (J), ``peak_P_act`` (W, the largest power into the load),
    ``peak_tau`` (Nm, |spring torque|), ``peak_current`` (A).  Ground truth of the built-in virtual
    rig (NaN on a real bus): ``true_peak_P_act`` (W), ``true_peak_spring_energy`` (J, the
    physical spring's tau^2 / 2k), ``true_peak_kinetic_energy`` (J, the load's M q_dot^2 / 2),
    ``true_final_current`` (A, at the last sample).  The policy:
    ``policy_calls``, ``policy_errors`` (exceptions and invalid returns), ``policy_slow`` (calls
    over the budget, discarded), ``policy_holds`` (cycles that held the last request),
    ``first_policy_error`` (text), ``policy_time`` (s per call: p50, p99, p99.9, max; wall clock,
    machine-dependent).  ``run`` is the driver's :class:`~sea_hil.host.stats.RunSummary`
    (transitions, timing).
    """

    ended: str  # END_OF_RUN, USER_STOP or the stop's reason ("" before a run)
    reason_text: str
    final_state: str
    stop_category: int | None
    fault: bool
    cycles: int  # control cycles, the controlled stop's at the end included
    stop_cycles: int  # of them, the controlled stop's (no policy call; the spring unloads)
    duration: float  # s, cycles x period (the run's clock)
    peak_E_p: float
    peak_P_act: float
    peak_tau: float
    peak_current: float
    true_peak_P_act: float
    true_peak_spring_energy: float
    true_peak_kinetic_energy: float
    true_final_current: float
    policy_calls: int
    policy_errors: int
    policy_slow: int
    policy_holds: int
    first_policy_error: str
    policy_time: dict[str, float]
    overruns: int
    missed_feedback: int
    bringup_error: str
    log_path: Path | None
    lockstep: bool
    run: RunSummary = field(repr=False)

    @property
    def ok(self) -> bool:
        """The run ended normally (the duration, the policy's End or an operator stop)."""
        return bool(self.ended) and not self.fault and not self.bringup_error


@dataclass(frozen=True)
class Limits:
    """The limits in force on an open rig (SI units; :attr:`Rig.limits`, also in every RigState).

    ``energy_max`` (J) and ``power_max`` (W): NaN with modulation off; ``K_max`` (Nm/rad) and
    ``D_max`` (Nm s/rad): the range an Impedance request is clamped to; ``tau_max`` (Nm): the
    largest tau* a Torque request is ever given (inf with modulation off).
    """

    modulation: str
    energy_max: float
    power_max: float
    K_max: float
    D_max: float
    tau_max: float


class _TruthPeaks:
    """Ground-truth peaks of the in-process rig (called on the rig's side at every sample)."""

    def __init__(self, k: float, M: float) -> None:
        self.k = k
        self.M = M
        self.reset()

    def reset(self) -> None:
        """A new run's peaks."""
        self.P_act = self.spring = self.kinetic = -math.inf
        self.current = math.nan

    def __call__(self, truth: Truth) -> None:
        if truth.P_act > self.P_act:
            self.P_act = truth.P_act
        spring = 0.5 * truth.tau * truth.tau / self.k
        if spring > self.spring:
            self.spring = spring
        kinetic = 0.5 * self.M * truth.q_dot * truth.q_dot
        if kinetic > self.kinetic:
            self.kinetic = kinetic
        self.current = truth.current


class Rig:
    """An open rig (from :func:`open_rig`): run a policy, log your own records, read the summary."""

    def __init__(self, session: Session, truth: _TruthPeaks | None, time_policy: bool = True) -> None:
        self._session = session
        self._truth = truth
        self._time_policy = time_policy
        self._runner: PolicyRunner | None = None
        self._topics: dict[str, UserTopic] = {}
        self._closed = False
        self._running = threading.Lock()  # held while run() runs: one run at a time

    # -- what the rig is

    @property
    def config(self) -> Config:
        """The validated configuration in force (configs/*.yaml with the overrides)."""
        return self._session.config

    @property
    def scenario(self) -> Scenario:
        """The virtual rig's world (its hand, walls, pulses, faults; a real rig ignores it)."""
        return self._session.scenario

    @property
    def period(self) -> float:
        """The control period, s."""
        return self._session.config.rig.period

    @property
    def lockstep(self) -> bool:
        """True: simulated time, deterministic; False: real time."""
        return self._session.lockstep

    @property
    def limits(self) -> Limits:
        """The limits in force (the configuration's, as the controller applies them)."""
        driver = self._session.driver
        assert driver is not None
        controller = driver.controller
        safety = self.config.controller.safety
        modulated = safety.modulation.value != "off"
        return Limits(modulation=safety.modulation.value,
                      energy_max=safety.energy_max if modulated else math.nan,
                      power_max=safety.power_max if modulated else math.nan,
                      K_max=controller.impedance.K_max, D_max=controller.impedance.D_max,
                      tau_max=controller.filter.tau_max)

    # -- running

    def run(self, policy: Policy, duration: float | None = None) -> Summary:
        """Call ``policy(state, t)`` once per control cycle for ``duration`` s (None: the
        scenario's duration; the free world's is 3600 s), until the policy returns
        :class:`~sea_hil.control.command.End`, an operator stop (:meth:`stop`) or a safety stop.

        ``state`` is a :class:`~sea_hil.control.command.RigState`, ``t`` (s) the time since the run
        started.  Each later run brings the rig up again first (the virtual rig's world starts
        again; the log holds every run).  Returns :meth:`summary` of this run; a failed bring-up
        raises :class:`~sea_hil.errors.BringupError`.
        """
        self._refuse_inside_the_policy("Rig.run", "return End() to end this run")
        if not callable(policy):
            raise TypeError(f"Rig.run: policy must be callable as policy(state, t), got "
                            f"{type(policy).__name__}")
        if duration is not None and (isinstance(duration, bool) or not isinstance(duration, int | float)
                                     or not math.isfinite(duration) or duration <= 0):
            raise ConfigError("Rig.run", "duration", f"{duration!r}: expected a number of seconds > 0")
        if self._closed:
            raise RuntimeError("Rig.run: the rig is closed (leave run() inside the with block)")
        if not self._running.acquire(blocking=False):
            raise RuntimeError("Rig.run: another run() of this rig is in progress (from another thread); "
                               "one rig runs one policy at a time")
        try:
            return self._run(policy, duration)
        finally:
            self._running.release()

    def _run(self, policy: Policy, duration: float | None) -> Summary:
        session = self._session
        driver = session.driver
        assert driver is not None
        # The policy's time: in lockstep the control thread's CPU time (a machine busy with other
        # work, which pre-empts the thread, does not make a policy slow or a run's numbers differ),
        # in real time the wall clock (a late command is late, whatever made it late).
        perf = time.thread_time if session.lockstep else time.perf_counter
        self._runner = PolicyRunner(policy, session.config, driver.controller,
                                    perf=perf if self._time_policy else _untimed)
        if self._truth is not None:
            self._truth.reset()
        if session.lockstep:  # simulated time: a collection costs time, not a deadline
            session.run(duration, self._runner)
        else:
            gc.collect()
            gc.freeze()  # no collection of the script's objects inside a policy call
            try:
                session.run(duration, self._runner)
            finally:
                gc.unfreeze()
        if session.bringup_error:
            raise BringupError(session.bringup_error)
        return self.summary()

    def stop(self) -> None:
        """Ask for an operator stop (reason USER_STOP, ``supervisor.user_stop_category``), from any
        thread or from the policy."""
        stop = self._session.options.stop
        assert stop is not None
        stop.request()

    def log(self, name: str, record: Any) -> None:
        """Log ``record`` (a dataclass instance of float, int, bool and str fields) on
        ``/user/<name>`` at the current cycle's time; the schema comes from the dataclass (first
        call).  Safe from the policy: it only enqueues.  Without a log it only checks the record."""
        topic = self._topics.get(name)
        if topic is None or type(record) is not topic.kind:
            if topic is not None:
                raise TypeError(f"/user/{name} logs {topic.kind.__name__} records, "
                                f"got {type(record).__name__}")
            topic = self._topics[name] = user_topic(name, type(record))
            logger = self._session.logger
            if logger is not None:
                logger.register_topic(topic.topic, topic.spec)
        values = topic.values(record)  # plain values, or a TypeError naming the field, here
        logger = self._session.logger
        clock = self._session.clock
        if logger is not None and clock is not None:
            logger.log(topic.topic, clock.wall_ns(), values)

    # -- results

    def summary(self) -> Summary:
        """The numbers of the run so far (complete after :meth:`run`; ``log_path`` after close)."""
        session = self._session
        result = session.result
        run = session.summary
        runner = self._runner
        truth = self._truth
        peaks = run.peaks
        nan = math.nan
        return Summary(
            ended=run.reason, reason_text=run.reason_text, final_state=run.final_state,
            stop_category=run.stop_category, fault=run.fault, cycles=run.cycles,
            stop_cycles=run.stop_cycles, duration=run.cycles * self.period,
            peak_E_p=peaks.get("E_p", 0.0), peak_P_act=peaks.get("P_act", 0.0),
            peak_tau=peaks.get("tau", 0.0), peak_current=peaks.get("current", 0.0),
            true_peak_P_act=truth.P_act if truth is not None and run.cycles else nan,
            true_peak_spring_energy=truth.spring if truth is not None and run.cycles else nan,
            true_peak_kinetic_energy=truth.kinetic if truth is not None and run.cycles else nan,
            true_final_current=truth.current if truth is not None else nan,
            policy_calls=runner.calls if runner else 0, policy_errors=runner.errors if runner else 0,
            policy_slow=runner.slow if runner else 0, policy_holds=runner.holds if runner else 0,
            first_policy_error=runner.first_error if runner else "",
            policy_time=percentiles(runner.times) if runner else {},
            overruns=run.overruns, missed_feedback=run.missed_feedback,
            bringup_error=session.bringup_error,
            log_path=result.log_path if result is not None else None, lockstep=session.lockstep, run=run)

    # -- shutdown

    def close(self) -> Summary:
        """Shut down in the guaranteed order (what leaving the ``with`` block does); idempotent.

        From inside the policy it is refused (RuntimeError: the policy's error stops the run);
        from another thread during a run it asks for an operator stop and waits for the run to
        end first."""
        self._refuse_inside_the_policy("Rig.close", "return End(), then close after run() returns")
        if not self._closed:
            if self._running.locked():  # a run in another thread: stop it, and let it end first
                self.stop()
            with self._running:
                if self._closed:
                    return self.summary()
                self._closed = True
                self._session.close()
        return self.summary()

    def _refuse_inside_the_policy(self, what: str, instead: str) -> None:
        runner = self._runner
        if runner is not None and runner.inside():
            raise RuntimeError(f"{what}: called from inside the policy, which runs on the control thread "
                               f"within this run; {instead}")

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _untimed() -> float:
    """A stopwatch that never advances: no policy call is slow."""
    return 0.0


def _bus_spec(bus: str | BusSpec | None, bus_options: Mapping[str, Any], config: Config) -> BusSpec | None:
    """``bus`` as a BusSpec; None = rig.yaml's bus (its ``virtual`` interface: the built-in rig)."""
    if isinstance(bus, BusSpec):
        return BusSpec(bus.interface, bus.channel, {**bus.options, **bus_options})
    if bus is None:
        configured = config.rig.bus
        if configured.interface == "virtual":
            if bus_options:
                raise ConfigError("open_rig", "bus_options",
                                  "need a bus (the built-in virtual rig has none to pass them to)")
            return None
        return BusSpec(configured.interface, configured.channel, dict(bus_options))
    if not isinstance(bus, str):
        raise ConfigError("open_rig", "bus",
                          f"{bus!r}: expected 'INTERFACE:CHANNEL' (e.g. 'socketcan:can0'), a BusSpec or None")
    interface, sep, channel = bus.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError("open_rig", "bus", f"{bus!r}: expected 'INTERFACE:CHANNEL', e.g. 'socketcan:can0'")
    return BusSpec(interface, channel, dict(bus_options))


def _scenario(scenario: str | Path | Scenario | None, config_dir: Path) -> Scenario:
    if scenario is None:
        return scenario_from_mapping("free", FREE_WORLD, "sea_hil.api.FREE_WORLD")
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | Path):
        return load_scenario(str(scenario), config_dir)
    raise ConfigError("open_rig", "scenario", f"{scenario!r}: expected a scenario name, a path, a Scenario "
                                              "or None (a free load)")


def open_rig(bus: str | BusSpec | None = None, *, config_dir: str | Path | None = None,
             log: str | Path | None = None, lockstep: bool | None = None,
             scenario: str | Path | Scenario | None = None, modulation: str | None = None,
             overrides: Iterable[str] = (), profiles: Iterable[str] = (),
             bus_options: Mapping[str, Any] | None = None, log_epoch: float | None = None,
             on_output: Callable[[ControlOutput], None] | None = None,
             on_truth: Callable[[Truth], None] | None = None, frames: bool = True,
             command_delay: float = 0.0, config: Config | None = None, time_policy: bool = True) -> Rig:
    """Open a rig and bring it up; use it as ``with open_rig(...) as rig:``.

    * ``bus``: None = rig.yaml's bus (as shipped, ``virtual``: the built-in virtual rig,
      in-process); ``"INTERFACE:CHANNEL"`` (``"socketcan:can0"``, ``"pcan:PCAN_USBBUS1"``,
      ``"udp_multicast:ff11::5ea"``, ...) or a :class:`~sea_hil.host.bus.BusSpec` = the rig on
      that python-can bus (real hardware or ``sea-hil sim``), never simulated here;
      ``bus_options``: further ``can.Bus`` keyword arguments.
    * ``config_dir``: rig.yaml, controller.yaml, supervisor.yaml (default: the shipped ones);
      ``profiles``: configs/profiles names applied first, then ``overrides`` (``"key.path=value"``
      as ``--set``), then ``modulation`` (``"on"``, ``"off"``, ``"release-aware"``,
      ``"dissipative"``, as ``--safety``).  ``config``: a validated configuration to use as it is
      instead (``profiles``, ``overrides`` and ``modulation`` must then be left out; scenario
      names are still looked up in ``config_dir``).
    * ``scenario``: the virtual rig's world (hand, walls, pulses, faults; a name of
      configs/scenarios, a path or a Scenario); its reference is what the rig holds until the policy
      asks for something else.  None = a free load at rest.
    * ``log``: an MCAP path (None: no log); ``log_epoch`` (lockstep): a fixed log time line, the
      file then identical for identical runs.
    * ``lockstep``: None = lockstep with the built-in rig, real time on a bus; True needs the
      built-in rig.  In real time the bring-up runs at the start of :meth:`Rig.run`, so the
      amplifier never sits enabled without commands while the script does something else.
    * ``on_output`` (every cycle's ControlOutput, on the control thread) and ``on_truth`` (the
      built-in rig's ground truth at every sample): observers; keep them cheap.
    * The built-in rig in lockstep only: ``frames=False`` calls it directly instead of over its
      in-process CAN bus (the same states, bit for bit, in about half the time; the log then holds
      no frames); ``command_delay`` (s, below one period) makes each command take effect that long
      after its sample, as on a real bus; ``time_policy=False`` does not time the policy's calls
      (no call is ever slow: the run then depends on nothing of the machine, as the safety
      campaign's episodes and their reproducers need).

    Bad arguments raise :class:`~sea_hil.errors.ConfigError` naming the argument; a bus that
    cannot be opened :class:`~sea_hil.errors.BusError`; a failed bring-up
    :class:`~sea_hil.errors.BringupError` (after the log is closed).
    """
    directory = Path(config_dir) if config_dir is not None else CONFIG_DIR
    if not directory.is_dir():
        raise ConfigError("open_rig", "config_dir", f"{str(directory)!r} is not a directory")
    if isinstance(overrides, str):
        raise ConfigError("open_rig", "overrides",
                          f"{overrides!r}: expected a list of 'key.path=value' strings")
    extra = [o for name in profiles for o in profile_overrides(name, directory)] + list(overrides)
    if modulation is not None:
        name = modulation.replace("_", "-") if isinstance(modulation, str) else modulation
        if name not in MODULATIONS:
            raise ConfigError("open_rig", "modulation", f"{modulation!r} is not one of {sorted(MODULATIONS)}")
        extra += MODULATIONS[name]
    if config is None:
        config = load_config(directory, extra)
    elif not isinstance(config, Config):
        raise ConfigError("open_rig", "config", f"{type(config).__name__}: expected a sea_hil Config or None")
    elif extra:
        raise ConfigError("open_rig", "config", "a Config is used as it is: leave profiles, overrides and "
                                                "modulation out (or build the Config with them)")
    world = _scenario(scenario, directory)
    spec = _bus_spec(bus, dict(bus_options or {}), config)
    if lockstep is not None and not isinstance(lockstep, bool):
        raise ConfigError("open_rig", "lockstep", f"{lockstep!r}: expected True, False or None")
    in_process = spec is None
    run_lockstep = in_process if lockstep is None else lockstep
    if run_lockstep and not in_process:
        raise ConfigError("open_rig", "lockstep", f"True needs the built-in virtual rig; a run on {spec} is "
                                                  "real time")
    if log is not None and not isinstance(log, str | Path):
        raise ConfigError("open_rig", "log", f"{log!r}: expected a path or None")
    if not frames and not run_lockstep:
        raise ConfigError("open_rig", "frames", "False needs the built-in virtual rig in lockstep")
    if not (isinstance(command_delay, int | float) and 0.0 <= command_delay < config.rig.period):
        raise ConfigError("open_rig", "command_delay",
                          f"{command_delay!r}: allowed [0, {config.rig.period}) s")
    if command_delay and not run_lockstep:
        raise ConfigError("open_rig", "command_delay", "needs the built-in virtual rig in lockstep")
    if not time_policy and not run_lockstep:
        raise ConfigError("open_rig", "time_policy",
                          "False needs lockstep: in real time a late command is late")
    plant = config.rig.plant
    truth = _TruthPeaks(plant.spring_stiffness, plant.load_inertia) if in_process else None

    def observe_truth(t: Truth) -> None:
        assert truth is not None
        truth(t)
        if on_truth is not None:
            on_truth(t)

    options = RunOptions(lockstep=run_lockstep, bus=spec, log_path=None if log is None else Path(log),
                         stop=StopRequest(), log_epoch=log_epoch, on_output=on_output,
                         on_truth=observe_truth if in_process else None, direct=not frames,
                         command_delay=float(command_delay))
    session = Session(config, world, options, bring_up_on_open=run_lockstep, guarded=True)
    session.__enter__()
    rig = Rig(session, truth, time_policy=time_policy)
    if session.bringup_error:
        rig.close()
        raise BringupError(session.bringup_error)
    return rig
