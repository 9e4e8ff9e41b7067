"""Motor-side momentum check: is what the encoders say possible under eq. (3)?  (pure)

Eq. (3), ``B theta_ddot = tau_m - k (theta - q) - friction``, integrated between the middles of
two control periods j < i gives the momentum balance

    B (v_i - v_j) = int (tau_m - tau) dt - int friction dt,

with ``v_m = (theta_m - theta_{m-1}) / h`` the mean flywheel speed over period m, ``tau_m`` the
zero-order-held motor torque of each period (the controller's ``tau_m_applied``) and ``tau`` the
measured spring torque at the samples.  Everything on the right is known to the host except
friction, which is bounded by the rig's friction parameters.  When the residual exceeds its
bound, one of the encoders is stuck or wrong (a stuck motor encoder shows no motion under a net
torque; a stuck load encoder gives a spring torque the flywheel does not feel), or the amplifier
does not apply the commanded torque.  The check needs no model of the load or of the hand.

Bound: ``tolerance + relative * int |tau_m - tau| dt + int (coulomb + viscous |v|) dt``: the
relative part covers the uncertainty of Kt and B, the absolute part encoder quantisation.
"""

from __future__ import annotations


class MomentumCheck:
    """Sliding-window momentum residual of the flywheel (Nm s)."""

    __slots__ = ("B", "_coulomb", "_h", "_head", "_last_theta", "_n", "_rel", "_tau", "_tol", "_u", "_v",
                 "_viscous", "bound", "count", "residual")

    def __init__(self, motor_inertia: float, period: float, window: float, tolerance: float,
                 relative: float, coulomb: float, viscous: float) -> None:
        self.B = motor_inertia
        self._h = period
        self._n = max(2, round(window / period))  # periods between the two velocities compared
        size = self._n + 1
        self._v = [0.0] * size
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
        self._head = 0
        self.count = 0
        self.residual = 0.0
        self.bound = 0.0

    def update(self, theta: float, tau: float, tau_m_applied: float) -> bool:
        """Add one valid sample (rad, Nm, Nm); True when the momentum balance is violated."""
        last = self._last_theta
        self._last_theta = theta
        if last is None:
            return False
        size = self._n + 1
        head = self._head
        self._v[head] = (theta - last) / self._h
        self._u[head] = tau_m_applied
        self._tau[head] = tau
        self._head = (head + 1) % size
        if self.count < size:
            self.count += 1
            if self.count < size:
                return False
        h = self._h
        newest = (self._head - 1) % size
        oldest = self._head  # the ring is full: the slot after the newest is the oldest
        impulse = 0.5 * h * (self._u[oldest] + self._u[newest])
        net = 0.0
        v_max = 0.0
        idx = oldest
        for step in range(size):
            u, t, v = self._u[idx], self._tau[idx], self._v[idx]
            if 0 < step < size - 1:
                impulse += h * u
            if step < size - 1:
                impulse -= h * t  # spring torque at the end of each period but the newest
                net += h * abs(u - t)
            if abs(v) > v_max:
                v_max = abs(v)
            idx = (idx + 1) % size
        self.residual = self.B * (self._v[newest] - self._v[oldest]) - impulse
        self.bound = (self._tol + self._rel * net
                      + self._n * h * (self._coulomb + self._viscous * v_max))
        return abs(self.residual) > self.bound
