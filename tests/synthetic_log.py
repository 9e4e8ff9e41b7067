"""A synthetic sea-hil log: real protocol frames (``Codec``) + per-cycle records.

For tests of the logger and the log tools, independent of the driver and the virtual rig. The
motion is a damped oscillation of the load after a release; the numbers are plausible, not a
simulation. The records are the driver's own types (ControlOutput, CycleTiming).
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

from sea_hil.control.controller import ControlOutput
from sea_hil.host.stats import CycleTiming
from sea_hil.log.writer import McapLogger
from sea_hil.protocol.codec import Codec, Endpoint
from sea_hil.protocol.frames import (
    AmpCommand,
    AmpState,
    AmpStatus,
    EncoderFeedback,
    Heartbeat,
    Node,
    NodeState,
    Payload,
    Sync,
)
from sea_hil.protocol.units import EncoderScale

PERIOD_NS = 5_000_000  # 200 Hz
T0_NS = 1_700_000_000_000_000_000


@dataclass
class SyntheticRun:
    """What :func:`write_synthetic_log` logged (the ground truth for tests)."""

    path: Path
    cycles: int
    frames: list[tuple[str, int, bytes, int]]  # (direction, id, data, log_time_ns), in log order
    logger: McapLogger


def write_synthetic_log(path: Path | str, cycles: int = 400, *, drop_rx_cycles: Collection[int] = (),
                        explain_drops: bool = False, stop_at: int | None = None,
                        modulation: bool = True, close: bool = True, **logger_kw: object) -> SyntheticRun:
    """Log ``cycles`` control cycles to ``path``.

    ``drop_rx_cycles``: cycles whose EncoderFeedback is *not* logged (an alive-counter gap);
    ``explain_drops``: also log a /log event saying frames are being dropped (fault injection);
    ``stop_at``: cycle at which the supervisor goes to a category 1 stop.
    """
    codec = Codec()
    host, enc, amp = (Endpoint(codec) for _ in range(3))
    k_spring, e_max, p_max = 0.551, 0.25 if modulation else float("inf"), 0.25 if modulation else float("inf")
    lg = McapLogger(Path(path), metadata={"sea-hil": {"interface": "virtual", "channel": "synthetic",
                                                      "rate_hz": "200", "modulation": "on" if modulation
                                                      else "off", "energy_max_J": "0.25",
                                                      "power_max_W": "0.25"}},
                    attachments=[("config.yaml", b"synthetic: true\n", "application/yaml")],
                    **logger_kw)  # type: ignore[arg-type]
    lg.start()
    frames: list[tuple[str, int, bytes, int]] = []

    def frame(direction: str, ep: Endpoint, payload: Payload, t_ns: int) -> None:
        msg = ep.make(payload, timestamp=t_ns / 1e9)
        frames.append((direction, msg.arbitration_id, bytes(msg.data), t_ns))
        lg.log_frame(direction, msg, t_ns, channel="virtual:synthetic", e2e="ok" if direction == "rx" else "")

    scale = EncoderScale(2000, 2000, 60 / 16)
    state = "INIT"
    lg.event(T0_NS, "INFO", "synthetic run started")
    e_act = e_con = 0.0
    for k in range(cycles):
        t_ns = T0_NS + k * PERIOD_NS
        t = k * PERIOD_NS / 1e9
        new_state = "RUN" if k > 0 else "INIT"
        if stop_at is not None and k >= stop_at:
            new_state = "STOPPING"
        if new_state != state or k % 200 == 0:
            changed = new_state != state
            state = new_state
            lg.log("/safety/supervisor", t_ns, {
                "t": t, "state": state,
                "reason": "ENERGY_LIMIT" if state == "STOPPING" else "BRINGUP_COMPLETE",
                "reason_code": 70 if state == "STOPPING" else 2,
                "reason_text": "E_p above E_max for 0.5 s" if state == "STOPPING" else "running",
                "stop_category": 1 if state == "STOPPING" else None, "changed": changed})
            if changed:
                lg.event(t_ns, "WARNING" if state == "STOPPING" else "INFO", f"supervisor -> {state}")
        if explain_drops and k in drop_rx_cycles and (k - 1) not in drop_rx_cycles:
            lg.event(t_ns, "WARNING", "fault injection: drop EncoderFeedback frames")
        frame("tx", host, Sync(k), t_ns)
        q = 2.0 * math.exp(-t) * math.cos(4 * t)
        q_dot = -2.0 * math.exp(-t) * (math.cos(4 * t) + 4 * math.sin(4 * t))
        theta = 0.8 * q
        tau = k_spring * (theta - q)
        fb = EncoderFeedback(k & 0xFF, scale.motor_counts(theta), scale.load_counts(q))
        if k in drop_rx_cycles:
            enc.counters.next("EncoderFeedback")  # sent on the bus, lost before the host
        else:
            frame("rx", enc, fb, t_ns + 200_000)
        current = 0.1 * math.sin(4 * t)
        frame("rx", amp, AmpStatus(AmpState.ENABLED, current, sync_echo=k & 0xFF,
                                            bus_voltage=24.0), t_ns + 250_000)
        frame("tx", host, AmpCommand(current, True, k & 0xFF), t_ns + 1_000_000)
        if k % 20 == 0:
            for ep, node, d in ((host, Node.HOST, "tx"), (enc, Node.ENCODER, "rx"),
                                (amp, Node.AMPLIFIER, "rx")):
                hb = Heartbeat(node, NodeState.OPERATIONAL, 1, 0, t)
                frame(d, ep, hb, t_ns + 2_000_000)
        K = 0.2755 * (0.5 if modulation and abs(q) > 1 else 1.0)
        e_p = 0.5 * K * q * q
        p_act = tau * q_dot
        e_act += p_act * PERIOD_NS / 1e9
        e_con += 1.1 * p_act * PERIOD_NS / 1e9
        out = ControlOutput(
            t=t, q=q, q_dot=q_dot, theta=theta, theta_dot=0.8 * q_dot, tau=tau, tau_ref=tau * 1.02,
            tau_m=0.1 * current, current=current, q_ref=0.0, K=K, D=0.02, K_nominal=0.2755, D_bar=0.02,
            energy_limited=K < 0.2755, power_limited=False, mode="on" if modulation else "off",
            E_p=e_p, V=e_p + 0.01, P_act=p_act, P_con=1.1 * p_act,
            E_act=e_act, E_con=e_con, behaviour="passive", active=False, saturated=False, bridged=False,
            energy_max=0.25 if modulation and k != 5 else float("nan"),
            power_max=0.25 if modulation else float("nan"))
        for topic in ("/sea/state", "/safety/impedance", "/safety/energy"):
            lg.log(topic, t_ns + 900_000, out)
        lg.log("/loop/timing", t_ns + 1_000_000, CycleTiming(
            k, t, 1e-5, 2.5e-4 if k not in drop_rx_cycles else float("nan"), 3e-4, 1e-3,
            False, k in drop_rx_cycles))
        lg.log("/sim/truth", t_ns, {"t": t, "q": q, "q_dot": q_dot, "theta": theta, "theta_dot": 0.8 * q_dot,
                                     "tau": tau, "tau_m": 0.1 * current, "tau_ext": 0.0,
                                     "P_act": p_act * 0.98, "e_max": e_max, "p_max": p_max})
    lg.event(T0_NS + cycles * PERIOD_NS, "INFO", "synthetic run finished")
    if close:
        lg.close()
    return SyntheticRun(Path(path), cycles, frames, lg)
