"""The event-loop stall meter: gaps between ticks, with drapes shown and time the machine lost told apart."""

from __future__ import annotations

import pytest

from app.ui import stall_meter
from app.ui.stall_meter import TickLog, machine_steal_s


def _ticks(monkeypatch, walls_ms, cpus_ms, steals_s) -> TickLog:
    clocks = iter(walls_ms), iter(cpus_ms), iter(steals_s)
    monkeypatch.setattr(stall_meter.time, "perf_counter", lambda: next(clocks[0]) / 1e3)
    monkeypatch.setattr(stall_meter.time, "thread_time", lambda: next(clocks[1]) / 1e3)
    monkeypatch.setattr(stall_meter, "machine_steal_s", lambda: next(clocks[2]))
    log = TickLog()
    for _ in walls_ms:
        log.beat()
    return log


def test_gaps_with_stolen_time_or_a_drape_shown_are_counted_apart(monkeypatch):
    walls = [0, 5, 10, 130, 135, 140, 400, 405, 460]  # gaps 5 5 120 5 5 260 5 55
    cpus = [0, 1, 2, 22, 23, 24, 25, 26, 81]  # the GUI thread computed 55 ms in the last gap
    steals = [0.0, 0.0, 0.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]  # the machine lost 100 ms during the 120 ms gap
    s = _ticks(monkeypatch, walls, cpus, steals).stalls(shows=[(0.150, 0.390)])  # a drape shown in the 260 ms gap
    assert (s.gaps, s.stolen, s.shown) == (8, 1, 1)
    assert s.stall == pytest.approx(55.0) and s.stall_any == pytest.approx(120.0)
    assert s.gui_cpu == pytest.approx(55.0)  # not the 20 ms counted in the gap the machine lost 100 ms in
    assert "55.0 ms" in s.describe()


def test_nothing_left_to_measure_is_an_error(monkeypatch):
    log = _ticks(monkeypatch, [0, 100], [0, 1], [0.0, 0.2])
    with pytest.raises(ValueError, match="nothing measured"):
        log.stalls()
    with pytest.raises(ValueError, match="two ticks"):
        TickLog().stalls()
    with pytest.raises(ValueError, match="no tick"):
        _ = TickLog().first


def test_machine_steal_reads_the_kernels_steal_column(monkeypatch, tmp_path):
    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 9000 3 0 1 250 0 0\ncpu0 50 0 25 4500 1 0 0 125 0 0\n")
    monkeypatch.setattr(stall_meter, "_STAT", str(stat))
    assert machine_steal_s() == pytest.approx(250 / stall_meter.os.sysconf("SC_CLK_TCK"))
    monkeypatch.setattr(stall_meter, "_STAT", str(tmp_path / "missing"))
    assert machine_steal_s() == 0.0

