"""Estimates shown before Grow: particles and strut length from the settings alone (no Blender)."""

from dataclasses import replace

from tpms_grower.core.model import estimate
from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation


def test_the_particle_estimate_is_close_to_a_grown_thesis_run(grown_thesis, thesis_settings):
    guess = estimate.patch_particles(thesis_settings)
    assert 0.7 * grown_thesis.state.particle_count <= guess <= 1.3 * grown_thesis.state.particle_count
    assert estimate.strut_length(thesis_settings) == min(thesis_settings.levels()) * thesis_settings.size


def test_estimates_scale_with_the_length_and_the_lattice(thesis_settings):
    finer = replace(thesis_settings, length_levels=(0.2, 0.01))
    # the area's particles go as 1/L^2, the boundary's as 1/L: the count grows between the two
    growth = estimate.patch_particles(finer) / estimate.patch_particles(thesis_settings)
    ratio = min(thesis_settings.levels()) / 0.01
    assert ratio < growth < ratio ** 2
    assert estimate.lattice_particles(finer, (2, 3, 4)) == estimate.patch_particles(finer) * 48 * 24
    assert estimate.patch_particles(replace(thesis_settings, length_levels=(0.5,))) == 5  # never below the seed


def test_the_soap_preset_estimates_are_within_30_percent():
    for name in ("P", "D"):
        settings = load_preset(name)[1]
        sim = Simulation(settings)
        sim.run()
        assert 0.7 * sim.state.particle_count <= estimate.patch_particles(settings) <= 1.3 * sim.state.particle_count


def test_every_single_length_preset_s_estimate_is_within_25_percent_of_what_it_grows():
    """A coarse net is mostly boundary (P-build: 20 particles, 14 of them on the patch's edges): the
    estimate counts both.  With ring radii the estimate is an upper bound by design (the cap's check)."""
    import json

    from tpms_grower.core.model.settings import preset_files

    checked = 0
    for name, path in sorted(preset_files().items()):
        settings = load_preset(name)[1]
        if settings.ring_radii:
            continue
        grown = json.loads(path.read_text())["expected_particles"]
        assert 0.75 * grown <= estimate.patch_particles(settings) <= 1.25 * grown, name
        checked += 1
    assert checked >= 20
