"""The rig's CAN protocol, host and device side alike: the DBC (:mod:`.dbc`), typed frames
(:mod:`.frames`), their encoding (:mod:`.codec`), end-to-end protection (:mod:`.e2e`), counts <-> SI
(:mod:`.units`) and a byte-level example cycle (:mod:`.examples`).

Only :mod:`.codec` and :mod:`.dbc` touch python-can and cantools; :mod:`.units` and
:mod:`.frames` are pure, so the control core may use them.
"""
