# Equivalent mutants of tools/mutation.py: changes that cannot alter behaviour, each with the reason.
# Reviewed; keyed by mutant id (module:function|operator|before -> after [#n]), not by line.
# An entry whose mutant no longer exists is listed as stale in the run's report.

# ------------------------------------------------------------------ supervisor
- id: "supervisor:<module>|constant|Reason.USER_STOP: 1 -> Reason.USER_STOP: 0"
  reason: >-
    STOP_CATEGORY[USER_STOP] is never read: trip() takes an operator stop's category from
    supervisor.user_stop_category (tested for 0 and 1); the entry only documents the shipped value.
- id: "supervisor:Supervisor._reset_counters|delete|self._last_theta: float | None = None -> pass"
  reason: >-
    _last_q and _last_theta are set together in one statement and tested together
    (`_last_q is not None and ...`); with _last_q None the check is skipped whatever _last_theta is.
- id: "supervisor:Supervisor._reset_counters|constant|self._gap = 1 -> self._gap = 0"
  reason: >-
    _gap is read only when a previous sample exists (_last_q not None), and the first valid sample
    after a reset sets it to 1 before any comparison; its initial value is never used.
- id: "supervisor:Supervisor._reset_counters|delete|self._stop_started: float | None = None -> pass"
  reason: >-
    _stop_started is read only in STOPPING, and every entry into STOPPING sets it first.
- id: "supervisor:Supervisor.bringup_complete|delete|self._reset_counters() -> pass"
  reason: >-
    The counters change only while RUNNING or STOPPING; the way back to BRINGUP is reset(), which
    resets them (and __init__ does before the first bring-up), so they are fresh here already.
- id: "supervisor:Supervisor.reset|delete|self._reset_counters() -> pass"
  reason: >-
    reset() leads to BRINGUP, where step() judges nothing; bringup_complete() resets the counters
    before RUNNING, so nothing can see the difference.
- id: "supervisor:Supervisor.trip|delete|self.stop_category = None -> pass"
  reason: >-
    END_OF_RUN reaches this line only from RUNNING (from STOPPING it ends the stop with the stop's
    reason, tested), where stop_category is None already (set only by a stop, cleared by reset()).
- id: "supervisor:Supervisor.step|boundary|t - self._stop_started >= self.stop_duration - 1e-09 -> t - self._stop_started > self.stop_duration - 1e-09"
  reason: >-
    With the 1 ns allowance for the round-off of sample times, >= and > differ only when the stop
    has lasted exactly category1_duration - 1 ns; the stop then ends one cycle later at most by a
    1 ns difference no sample time makes (tested: it ends at exactly the duration).
- id: "supervisor:Supervisor.step|constant|self.stop_duration - 1e-09 -> self.stop_duration - 2e-09"
  reason: >-
    A 1 ns or 2 ns allowance for the round-off of sample times (n x h is off by ~1e-15 s); the stop
    ends at the same sample either way.
- id: "supervisor:Supervisor.step|delete|return self._decision(False) -> pass"
  reason: >-
    In STOPPING, falling through reaches `if self.state is not State.RUNNING: return
    self._decision(False)`: the same answer.
- id: "supervisor:Supervisor._category0|bool|self._last_q is not None and self._last_theta is not None -> self._last_q is not None or self._last_theta is not None"
  reason: >-
    _last_q and _last_theta are always both None or both set (one assignment, one reset), so and/or
    agree.
- id: "supervisor:Supervisor._category0|delete|return None -> pass #2"
  reason: "The last statement of the method; without it the method returns None all the same."
- id: "supervisor:Supervisor._category1|delete|return None -> pass"
  reason: "The last statement of the method; without it the method returns None all the same."

- id: "supervisor:Supervisor._reset_counters|delete|self._last_sample_t = 0.0 -> pass"
  reason: >-
    _last_sample_t is read only with a previous sample (_last_q not None), and the statement that
    sets _last_q sets it too.
- id: "supervisor:Supervisor._reset_counters|constant|self._last_sample_t = 0.0 -> self._last_sample_t = 1.0"
  reason: >-
    _last_sample_t is read only with a previous sample (_last_q not None), and the statement that
    sets _last_q sets it too.

# ------------------------------------------------------------------ impedance
- id: "impedance:nominal_damping|boundary|K > 0.0 -> K >= 0.0"
  reason: "At K = 0 the formula gives 2 M zeta sqrt(0 / M) = 0.0, the value of the other branch."
- id: "impedance:limited_damping|boundary|D_bar < D -> D_bar <= D"
  reason: "The clamp max(D, D_bar) at D == D_bar returns the same value either way."
- id: "impedance:field_potential|boundary|x <= 0.0 -> x < 0.0"
  reason: "At x = 0 the next branch returns K_nominal 0^2 / 2 = 0.0 as well."
- id: "impedance:field_potential|boundary|cap >= K_nominal * q_s -> cap > K_nominal * q_s"
  reason: >-
    At cap == K_nominal q_s the capped branch has x1 = cap / K = q_s and x2 = 2 E_max / cap = q_s:
    the same corners as the uncapped one (continuous in cap).
- id: "impedance:field_potential|boundary|x <= x1 -> x < x1"
  reason: "The potential is continuous at the corner x1; both pieces give K x1^2 / 2 there."
- id: "impedance:field_potential|boundary|x <= x2 -> x < x2"
  reason: "The potential is continuous at the corner x2 (ln(x2 / x2) = 0); both pieces agree there."

# ------------------------------------------------------------------ estimator
- id: "estimator:StateEstimator.update|delete|self.momentum_integral = self._M * self.q_dot -> pass"
  reason: >-
    At the first valid sample q_dot is 0 and momentum_integral is 0 (reset(); bridging does
    nothing before the first sample; set_memory() clears _first), so M q_dot = 0 = the value kept.

# ------------------------------------------------------------------ plausibility
- id: "plausibility:MomentumCheck.__init__|constant|[0.0] -> [1.0]"
  reason: "Ring slots are read only once written (the check waits for a full window)."
- id: "plausibility:MomentumCheck.__init__|constant|[0.0] -> [1.0] #2"
  reason: "Ring slots are read only once written (the check waits for a full window)."
- id: "plausibility:MomentumCheck.__init__|constant|[0.0] -> [1.0] #3"
  reason: "Ring slots are read only once written (the check waits for a full window)."
- id: "plausibility:MomentumCheck.__init__|constant|[0.0] -> [1.0] #4"
  reason: "Ring slots are read only once written (the check waits for a full window)."
- id: "plausibility:MomentumCheck.reset|constant|self._last_t = 0.0 -> self._last_t = 1.0"
  reason: "_last_t is read only with a previous sample (_last_theta not None), which sets it."
- id: "plausibility:MomentumCheck.reset|constant|self._head = 0 -> self._head = 1"
  reason: >-
    The ring is circular and read only when full, relative to _head (oldest = _head, newest =
    _head - 1): where it starts does not matter.
- id: "plausibility:MomentumCheck.update|boundary|abs(self._v[idx]) > v_max -> abs(self._v[idx]) >= v_max"
  reason: "A running maximum; replacing it by an equal value changes nothing."

# ------------------------------------------------------------------ protocol
- id: "packing:_to_raw|not|not inner.is_float -> inner.is_float"
  reason: >-
    A fast path: without it the identity conversion takes cantools' own numeric_scaled_to_raw,
    which for integer signals is the same round(value) (tests/test_packing.py compares with cantools).
- id: "packing:_to_raw|delete|return round -> pass"
  reason: >-
    A fast path: the fall-through returns cantools' numeric_scaled_to_raw, round(value) for an
    integer identity conversion.
- id: "packing:_to_raw|bool|kind == 'LinearConversion' and (not inner.is_float) -> kind == 'LinearConversion' or not inner.is_float"
  reason: >-
    Float signals are refused before _to_raw is called, so `not is_float` is always true here; the
    only other kind reaching this line, LinearIntegerConversion, computes the same
    round((value - offset) / scale).
- id: "packing:_to_raw|negate|kind == 'LinearConversion' -> kind != 'LinearConversion'"
  reason: >-
    Linear signals then take cantools' numeric_scaled_to_raw (the same formula), integer-linear
    ones the lambda (the same round((value - offset) / scale)): equal raw values.
- id: "packing:_to_raw|not|not inner.is_float -> inner.is_float #2"
  reason: >-
    Float signals never reach _to_raw (refused first), so the condition is false and the linear
    signal takes cantools' own numeric_scaled_to_raw: the same formula.
- id: "packing:_to_raw|delete|return lambda value: round((value - offset) / scale) -> pass"
  reason: "A fast path of cantools' numeric_scaled_to_raw for linear integer signals, which follows."
- id: "units:_floor_counts|boundary|abs(x - n) < 1e-09 -> abs(x - n) <= 1e-09"
  reason: >-
    The allowance for float rounding of counts -> rad -> counts (~1e-12 counts); no position is
    exactly 1e-9 counts (3e-12 rad) from an edge but by that rounding.
- id: "units:_floor_counts|constant|abs(x - n) < 1e-09 -> abs(x - n) < 2e-09"
  reason: >-
    The same allowance, 1e-9 or 2e-9 counts (3e-12 or 6e-12 rad): rounding of theta(n) is ~1e-12
    counts, and no encoder resolves a thousandth of a nanoradian.
- id: "units:CountUnwrapper.update|arith|self.modulo // 2 -> self.modulo / 2"
  reason: "The modulo is a power of two (2^20): modulo // 2 == modulo / 2, compared with integers."
- id: "units:CountUnwrapper.update|arith|self.modulo // 2 -> self.modulo / 2 #2"
  reason: "The modulo is a power of two (2^20): modulo // 2 == modulo / 2, compared with integers."

# ------------------------------------------------------------------ monitor (energy_monitor.py)
- id: "energy_monitor:EnergyMonitor.__init__|constant|[0.0] -> [1.0]"
  reason: "__init__ calls reset(), which zeroes every ring before use."
- id: "energy_monitor:EnergyMonitor.__init__|constant|[0.0] -> [1.0] #2"
  reason: "__init__ calls reset(), which zeroes every ring before use."
- id: "energy_monitor:EnergyMonitor.__init__|constant|[0.0] -> [1.0] #3"
  reason: "__init__ calls reset(), which zeroes every ring before use."
- id: "energy_monitor:EnergyMonitor.__init__|constant|[0.0] -> [1.0] #4"
  reason: "__init__ calls reset(), which zeroes every ring before use."
- id: "energy_monitor:EnergyMonitor.__init__|constant|[0.0] -> [1.0] #5"
  reason: "__init__ calls reset(), which zeroes every ring before use."
- id: "energy_monitor:EnergyMonitor.reset|delete|self._theta = self._q = self._tau = 0.0 -> pass"
  reason: "Read only once _started; the first valid sample after reset() sets all three."
- id: "energy_monitor:EnergyMonitor.reset|constant|self._theta = self._q = self._tau = 0.0 -> self._theta = self._q = self._tau = 1.0"
  reason: "Read only once _started; the first valid sample after reset() sets all three."
- id: "energy_monitor:EnergyMonitor.reset|delete|self._round_trip = 0.0 -> pass"
  reason: "Read only once _started; the first valid sample sets it (tested)."
- id: "energy_monitor:EnergyMonitor.reset|constant|self._round_trip = 0.0 -> self._round_trip = 1.0"
  reason: "Read only once _started; the first valid sample sets it (tested)."
- id: "energy_monitor:EnergyMonitor.reset|constant|self._gap = 0 -> self._gap = 1"
  reason: "The first valid sample sets _gap = 0 before it is used as a period count."
- id: "energy_monitor:EnergyMonitor.reset|constant|self._tau_m_sum = 0.0 -> self._tau_m_sum = 1.0"
  reason: "The first valid sample sets _tau_m_sum = 0 before it is used."
- id: "energy_monitor:EnergyMonitor.reset|constant|self._head = 0 -> self._head = 1"
  reason: >-
    The rings are circular and read relative to _head and _count (newest = head - 1, oldest =
    head - count): where they start does not matter.
- id: "energy_monitor:EnergyMonitor.reset|delete|ring[i] = 0.0 -> pass"
  reason: >-
    Slots are read only within _count, i.e. after they were written since the reset; the running
    sums are reset separately.
- id: "energy_monitor:EnergyMonitor.reset|constant|ring[i] = 0.0 -> ring[i] = 1.0"
  reason: >-
    Slots are read only within _count, i.e. after they were written since the reset; the running
    sums are reset separately.
- id: "energy_monitor:EnergyMonitor._push|boundary|old_a > 0.0 -> old_a >= 0.0"
  reason: "Differs only for old_a == 0, which subtracts 0.0 either way."
- id: "energy_monitor:EnergyMonitor._push|boundary|old_a < 0.0 -> old_a <= 0.0"
  reason: "Differs only for old_a == 0, which subtracts 0.0 either way."
- id: "energy_monitor:EnergyMonitor._push|boundary|d_act > 0.0 -> d_act >= 0.0"
  reason: "Differs only for d_act == 0, which adds 0.0 either way."
- id: "energy_monitor:EnergyMonitor._push|boundary|d_act < 0.0 -> d_act <= 0.0"
  reason: "Differs only for d_act == 0, which adds 0.0 either way."
- id: "energy_monitor:EnergyMonitor.balance|delete|return 0.0 -> pass"
  reason: >-
    For fewer than two periods the general formula gives 0 as well: with one slot newest = oldest
    (V - V - (s - s)); with none the zeroed rings give 0.
- id: "energy_monitor:LimitMonitor.__init__|constant|[0.0] -> [1.0]"
  reason: "__init__ calls reset(), which zeroes the ring before use."
- id: "energy_monitor:LimitMonitor.update|boundary|P_act > self.power_max -> P_act >= self.power_max"
  reason: "At P_act == P_max the excess (P_act - P_max) h is 0.0 either way."
- id: "energy_monitor:LimitMonitor.update|arith|head + 1 -> head - 1"
  reason: >-
    Walking the ring backwards still overwrites, each cycle, the slot written one window ago: the
    same sliding sum.
- id: "energy_monitor:LimitMonitor.update|boundary|self._sum < 0.0 -> self._sum <= 0.0"
  reason: "Sets 0.0 where it is 0.0 already."
- id: "energy_monitor:LimitMonitor.update|boundary|reference_power > 0.0 -> reference_power >= 0.0"
  reason: "At reference_power == 0 it adds 0.0 either way."

# ------------------------------------------------------------------ amplifier firmware
- id: "amplifier:Range.__contains__|boundary|value >= self.minimum - 1e-12 -> value > self.minimum - 1e-12"
  reason: >-
    The 1e-12 allowance is for the rounding of decoded DBC values (resolution 1 ms); a value exactly
    1e-12 below the minimum does not occur (the ends themselves are tested accepted).
- id: "amplifier:Range.__contains__|constant|self.minimum - 1e-12 -> self.minimum - 2e-12"
  reason: "A 1e-12 or 2e-12 s rounding allowance on timeouts that the DBC resolves to 1e-3 s."
- id: "amplifier:Range.__contains__|boundary|value <= self.maximum + 1e-12 -> value < self.maximum + 1e-12"
  reason: >-
    The 1e-12 allowance is for the rounding of decoded DBC values; a value exactly 1e-12 above the
    maximum does not occur (the ends themselves are tested accepted).
- id: "amplifier:Range.__contains__|constant|self.maximum + 1e-12 -> self.maximum + 2e-12"
  reason: "A 1e-12 or 2e-12 s rounding allowance on timeouts that the DBC resolves to 1e-3 s."
- id: "amplifier:Amplifier.check|boundary|abs(current) > self.current_limit + _OVERCURRENT_MARGIN -> abs(current) >= self.current_limit + _OVERCURRENT_MARGIN"
  reason: >-
    Differs only for a current of exactly the limit + 1 mA (the MeasuredCurrent resolution) in
    floating point; 0.5 mA above is tested tolerated and 1.5 mA above tripping.
- id: "amplifier:Amplifier._cause_active|delete|return False -> pass"
  reason: "The last statement; without it the method returns None, which the caller tests as false."
- id: "amplifier:Amplifier._expired|boundary|now - since > timeout + TOLERANCE -> now - since >= timeout + TOLERANCE"
  reason: >-
    TOLERANCE (1 ns) allows for the rounding of sums of control periods; an age of exactly the
    timeout + 1 ns is not a time the clock produces (the timeout itself is tested not expired).
- id: "packing:MessagePacker.__init__|constant|scale == 1 -> scale == 0"
  reason: >-
    A decode fast path: without it an unscaled signal is decoded as raw * 1 + 0, the same number
    (tests/test_packing.py compares every decode with cantools).
- id: "packing:MessagePacker.__init__|constant|1 << sig.length - 1 if sig.is_signed else 0 -> 1 << sig.length - 1 if sig.is_signed else 1"
  reason: "The sign bit is used only for signed signals (`if signed and raw & sign`); unsigned ones never read it."
- id: "codec:Codec.encode|constant|sig[CRC_SIGNAL] = 0 -> sig[CRC_SIGNAL] = 1"
  reason: >-
    A placeholder: byte 0 is overwritten with the CRC over the ID and bytes 1..7 right after
    packing, so its packed value never reaches the frame.
- id: "amplifier:Amplifier.__init__|delete|self._enabled_this_sync = False -> pass"
  reason: >-
    Read only for an Enable=1 command carrying the latest Sync's SyncEcho, i.e. after a sync(),
    which sets it; before the first Sync every Enable=1 is stale on its SyncEcho alone.
- id: "amplifier:Amplifier.__init__|constant|self._enabled_this_sync = False -> self._enabled_this_sync = True"
  reason: >-
    Read only for an Enable=1 command carrying the latest Sync's SyncEcho, i.e. after a sync(),
    which sets it to False; before the first Sync every Enable=1 is stale on its SyncEcho alone.
