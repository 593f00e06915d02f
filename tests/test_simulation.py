import json
import subprocess
import sys

import numpy as np
import pytest

from tpms_grower.core.settings import Settings
from tpms_grower.core.errors import SolverDiverged
from tpms_grower.core.simulation import Simulation


def test_snapshot_resumes_bit_identically(thesis_settings):
    straight = Simulation(thesis_settings)
    straight.step(437)
    straight.step(163)

    first = Simulation(thesis_settings)
    first.step(437)
    arrays = {k: np.array(v) for k, v in first.snapshot().items()}  # plain arrays, as stored
    assert arrays["positions"].dtype == np.float64
    resumed = Simulation.from_snapshot(thesis_settings, arrays)
    resumed.step(163)

    a, b = straight.snapshot(), resumed.snapshot()
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), key


def test_same_seed_same_growth_in_two_processes(tmp_path):
    script = ("import sys, numpy as np; from tpms_grower.core.settings import load_preset;"
              "from tpms_grower.core.simulation import Simulation;"
              "s = Simulation(load_preset('P-thesis')[1]); s.run();"
              "np.save(sys.argv[1], s.state.positions)")
    for name in ("one", "two"):
        subprocess.run([sys.executable, "-c", script, str(tmp_path / name)], check=True)
    one, two = np.load(tmp_path / "one.npy"), np.load(tmp_path / "two.npy")
    assert np.array_equal(one, two)


def test_a_different_seed_grows_a_different_net(thesis_settings, grown_thesis):
    from dataclasses import replace

    other = Simulation(replace(thesis_settings, seed=1))
    other.run()
    assert other.state.particle_count != grown_thesis.state.particle_count or not np.array_equal(
        other.state.positions, grown_thesis.state.positions)


def test_divergence_stops_and_keeps_the_last_state_that_passed_the_disk_check(thesis_settings):
    from dataclasses import replace

    from tpms_grower.core.topology import check_disk

    sim = Simulation(replace(thesis_settings, dt=5.0, k=1e6))  # an exploding step
    with pytest.raises(SolverDiverged, match=r"diverged at iteration \d+; kept the last state that passed the "
                                             r"disk check \(iteration \d+\)"):
        sim.step(100)
    assert np.isfinite(sim.state.positions).all()
    check_disk(sim.cell, sim.state, sim.size)  # a disk, not folded in the chart: no particles piled on corners
    # the kept state grows on with sane settings
    sane = Simulation.from_snapshot(thesis_settings, sim.snapshot())
    assert sane.step(50) == 50 and np.isfinite(sane.state.positions).all()
