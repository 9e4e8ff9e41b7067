"""`sea-hil experiment paper --short`: the paper's qualitative claims hold on the virtual rig."""

from __future__ import annotations

import numpy as np

from sea_hil.cli import main
from sea_hil.config.loading import load_config
from sea_hil.log.reader import Log


def test_paper_experiment_reproduces_the_qualitative_claims(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["experiment", "paper", "--short", "--quiet", "--out", str(out)]) == 0
    config = load_config()
    e_max = config.controller.safety.energy_max
    off, on = Log(out / "paper-off.mcap"), Log(out / "paper-on.mcap")
    e_on = on.arrays("/safety/energy")
    p_off_true = np.nanmax(off.arrays("/sim/truth")["P_act"])
    p_on_true = np.nanmax(on.arrays("/sim/truth")["P_act"])
    # With modulation the stored energy is capped at E_max (+2 %), in every cycle.
    assert np.nanmax(e_on["E_p"]) <= 1.02 * e_max
    # Without it, releasing the stored energy gives the paper's > 2 W peak ...
    assert p_off_true > 2.0
    assert np.nanmax(off.arrays("/safety/energy")["E_p"]) > 2 * e_max
    # ... and modulation cuts the peak power far below that.
    assert p_on_true < 0.3 * p_off_true
    # The report and the figures are there, and the summary tells the user where.
    report = (out / "report.md").read_text()
    assert "paper, off" in report and "does NOT hold" not in report
    for case in ("off", "on"):
        figures = sorted((out / f"figures-{case}").glob("*.png"))
        assert len(figures) >= 3 and all(f.stat().st_size > 10_000 for f in figures)
        assert all(f.name in report for f in figures)
    printed = capsys.readouterr().out
    assert str(out / "report.md") in printed and "Foxglove" in printed
