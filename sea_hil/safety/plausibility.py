"""Motor-side momentum check: is what the encoders say possible under eq. (3)?  (pure)

Eq. (3), ``B theta_ddot = tau_m - k (theta - q) - friction``, integrated between the middles of
two control periods j < i gives the momentum balance

    B (v_i - v_j) = int (tau_m - tau) dt - int friction dt,

with ``v_m = (theta_m - theta_{m-1}) / dt_m`` the mean flywheel speed over period m (``dt_m`` the
time between its two samples: ``h`` in lockstep, jittering in real time), ``tau_m`` the
zero-order-held motor torque of each period (the controller's ``tau_m_applied``) and ``tau`` the
measured spring torque at the samples.  Everything on the right is known to the host except
friction, which is bounded by the rig's friction parameters.  When the residual exceeds its
bound, one of the encoders is stuck or wrong (a stuck motor encoder shows no motion under a net
torque; a stuck load encoder gives a spring torque the flywheel does not feel), or the amplifier
does not apply the commanded torque.  The check needs no model of the load or of the hand.

Bound: ``2 B r / dt + tolerance + relative * int |tau_m - tau| dt + int (coulomb + viscous |v|) dt
+ sum |tau_m step| delta + 2 B |v|max delta / dt``: the first term is the motor encoder's
quantisation (resolution r rad; each mean speed is off by less than r / dt, so their difference by
less than 2 r / dt -- it grows with the control rate), the relative part covers the uncertainty of
Kt and B, the last two the uncertainty delta (``rig.bus.timing_uncertainty``) of when each new
command took effect and of when each sample was taken, the tolerance the rest.
"""

from __future__ import annotations


class MomentumCheck:
    """Sliding-window momentum residual of the flywheel (Nm s)."""

    __slots__ = ("B", "_coulomb", "_dt", "_h", "_head", "_last_t", "_last_theta", "_n", "_quant", "_rel",
                 "_tau", "_timing", "_tol", "_u", "_v", "_viscous", "bound", "count", "residual")

    def __init__(self, motor_inertia: float, period: float, window: float, tolerance: float,
                 relative: float, coulomb: float, viscous: float, resolution: float,
                 timing_uncertainty: float = 0.0) -> None:
        """Rig constants in SI; ``resolution`` is the flywheel angle of one motor count (rad)."""
        self._timing = timing_uncertainty
        self.B = motor_inertia
        self._quant = 2.0 * motor_inertia * resolution  # Nm s^2 (divided by dt)
        self._h = period
        self._n = max(2, round(window / period))  # periods between the two velocities compared
        size = self._n + 1
        self._v = [0.0] * size
        self._dt = [0.0] * size
        self._u = [0.0] * size
        self._tau = [0.0] * size
        self._tol = tolerance
        self._rel = relative
        self._coulomb = coulomb
        self._viscous = viscous
        self.reset()

    def reset(self) -> None:
        """Forget the history (after a missed sample: the window must be contiguous)."""
        self._last_theta: float | None = None
        self._last_t = 0.0
        self._head = 0
        self.count = 0
        self.residual = 0.0
        self.bound = 0.0

    def update(self, t: float, theta: float, tau: float, tau_m_applied: float) -> bool:
        """Add one valid sample (s, rad, Nm, Nm); True when the momentum balance is violated."""
        last, last_t = self._last_theta, self._last_t
        self._last_theta, self._last_t = theta, t
        if last is None:
            return False
        dt = t - last_t if t > last_t else self._h
        size = self._n + 1
        head = self._head
        self._v[head] = (theta - last) / dt
        self._dt[head] = dt
        self._u[head] = tau_m_applied
        self._tau[head] = tau
        self._head = (head + 1) % size
        if self.count < size:
            self.count += 1
            if self.count < size:
                return False
        newest = (self._head - 1) % size
        oldest = self._head  # the ring is full: the slot after the newest is the oldest
        dts, us, taus = self._dt, self._u, self._tau
        # from the middle of the oldest period to the middle of the newest one
        impulse = 0.5 * (dts[oldest] * us[oldest] + dts[newest] * us[newest])
        net = 0.0
        steps = 0.0
        span = 0.0
        v_max = 0.0
        idx = oldest
        for step in range(size):
            nxt = (idx + 1) % size
            if 0 < step < size - 1:
                impulse += dts[idx] * us[idx]
            if step < size - 1:
                # spring torque at the sample ending period idx, held half a period each side
                w = 0.5 * (dts[idx] + dts[nxt])
                impulse -= w * taus[idx]
                net += w * abs(us[idx] - taus[idx])
                span += w
            if step > 0:
                steps += abs(us[idx] - us[(idx - 1) % size])
            if abs(self._v[idx]) > v_max:
                v_max = abs(self._v[idx])
            idx = nxt
        self.residual = self.B * (self._v[newest] - self._v[oldest]) - impulse
        dt_min = min(dts[oldest], dts[newest])
        self.bound = (self._quant / dt_min + self._tol + self._rel * net + steps * self._timing
                      + 2.0 * self.B * v_max * self._timing / dt_min
                      + span * (self._coulomb + self._viscous * v_max))
        return abs(self.residual) > self.bound
