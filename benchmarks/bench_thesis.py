"""Thesis-mode speed: ms per solver step and per topology pass at ~100, 1 000 and 10 000 particles,
and seconds for the whole P-thesis growth.  Prints a Markdown table.

    .venv/bin/python benchmarks/bench_thesis.py
"""

import platform
import time
from dataclasses import replace

import numpy as np

from tpms_grower.core.thesis.engine import grow_pass
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation
from tpms_grower.core.model.disk import check_disk


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def grown(settings, target):
    sim = Simulation(replace(settings, length_levels=(), length_start=0.23, length_rate=0.7, length_target=target,
                             level_step_cap=400))
    sim.run()
    return sim


def main():
    _, thesis = load_preset("P-thesis")
    whole = []
    for _ in range(3):
        sim = Simulation(thesis)
        t = time.perf_counter()
        sim.run()
        whole.append(time.perf_counter() - t)
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}")
    print(f"P-thesis growth: {min(whole):.3f} s (best of 3), {sim.state.particle_count} particles, "
          f"{sim.iteration} iterations\n")
    print("| particles | springs | ms per step | ms per topology pass | growth to it, s |")
    print("|---:|---:|---:|---:|---:|")
    for target in (0.025, 0.0069, 0.00215):
        t = time.perf_counter()
        sim = grown(thesis, target)
        growth_s = time.perf_counter() - t
        check_disk(sim.cell, sim.state, sim.size)
        n_steps = 200
        saved = sim.snapshot()

        def steps():
            s2 = Simulation.from_snapshot(sim.settings, saved)
            t0 = time.perf_counter()
            for _ in range(n_steps):
                s2.net = s2.engine.move(s2)  # the simulation assigns what the engine returns
            return (time.perf_counter() - t0) / n_steps

        step_s = min(steps() for _ in range(3))
        rng = np.random.default_rng(0)
        s = sim.settings
        pass_s = best_of(lambda: grow_pass(sim.cell, sim.constraints, sim.state, sim.ideal_length, s.ring_radii,
                                           s.split_threshold, s.collapse_threshold, sim.engine.held_segments, rng), 5)
        print(f"| {sim.state.particle_count} | {sim.state.spring_count} | {step_s * 1e3:.3f} | "
              f"{pass_s * 1e3:.2f} | {growth_s:.1f} |")


if __name__ == "__main__":
    main()
