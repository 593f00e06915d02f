import os
import tempfile

# Before anything imports bpy: Blender must never write to the user's own settings folder.
os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="tpms-blender-user-")

import numpy as np
import pytest

from tpms_grower.core.model.settings import load_preset
from tpms_grower.core.product.simulation import Simulation

THESIS_TABLE = [(150, 5, 8), (90, 10, 19), (60, 14, 29), (40, 30, 71), (25, 55, 138), (20, 79, 205)]


def cell_inequality_violation(positions: np.ndarray, a: float) -> float:
    """How far particles are outside 0 <= y <= x <= z <= a/2 (0 inside), in units of a."""
    x, y, z = positions.T
    return float(max(0.0, (-y).max(), (y - x).max(), (x - z).max(), (z - a / 2).max()) / a)


@pytest.fixture(scope="session")
def thesis_settings():
    return load_preset("P-thesis")[1]


@pytest.fixture(scope="session")
def grown_thesis(thesis_settings):
    sim = Simulation(thesis_settings)
    sim.run()
    return sim


# The slow tests, left out by ``./tpms test -m "not slow"`` (the quick loop; ``./tpms test`` runs them
# all).  Chosen by their measured durations (pytest --durations): the Blender test files (they grow and
# evaluate modifier stacks in Blender; test_blender_compat's and test_blender_bounds' checks take
# seconds and stay in), the processes that install or build the extension or render, and the tests
# that grow large nets, many presets or a parts kit through the command line.
SLOW_MODULES = {
    "test_blender.py", "test_blender_extension.py", "test_blender_fabrication.py",
    "test_blender_k_cells.py", "test_blender_clp.py", "test_blender_modal.py", "test_blender_presets.py", "test_blender_render.py",
    "test_blender_robustness.py", "test_blender_stack.py", "test_blender_steering.py",
    "test_blender_thickness.py", "test_blender_data_cells.py", "test_blender_scene_data.py",
    "test_blender_materials.py", "test_blender_cell_size.py", "test_render_signals.py", "test_install.py", "test_build_extension.py", "test_presets_fuzz.py",
    "test_cells_fuzz.py",
}
SLOW_TESTS = {  # module -> test functions (every parameter of each), or one parameter: "test_x[1]"
    "test_cell_names.py": {"test_the_headless_render_of_a_data_cell_finds_it_in_blender_s_cell_menu",
                           "test_the_headless_render_reports_a_data_folder_s_impostor_once"},
    "test_cli.py": {"test_grow_render_writes_a_presentation_png_headless", "test_a_rerun_replaces_the_previous_output"},
    "test_cli_robustness.py": {"test_a_signal_gives_one_line_and_leaves_nothing",
                               "test_concurrent_runs_into_one_folder_both_succeed",
                               "test_a_kill_at_any_rename_of_the_publish_step_loses_no_output",
                               "test_a_users_file_anywhere_in_an_earlier_output_is_refused_and_kept",
                               "test_the_report_lists_the_files_of_sub_folders_and_a_new_kit_replaces_the_old_whole",
                               "test_a_failing_write_leaves_the_earlier_output_whole",
                               "test_a_temporary_folder_is_swept_exactly_when_its_lock_is_free"},
    "test_fabrication.py": {"test_coverage_search_finds_the_fewest_lengths", "test_p_build_six_lengths_within_one_percent",
                            "test_schwarz_d_six_standard_lengths", "test_joint_types_counted_in_the_report",
                            "test_cutlist_lengths_are_the_module_obj_edges", "test_svg_and_rings_csv_parse",
                            "test_a_printable_hub_per_joint_type",
                            "test_the_catalogue_cells_six_standard_lengths_within_one_percent",
                            "test_the_command_lines_kit_names_its_length_unit_in_every_file",
                            "test_the_default_p_sheet_reads_at_a4", "test_every_presets_sheet_reads_at_a4"},
    "test_clp.py": {"test_cli_grows_the_default_preset_with_six_standard_lengths", "test_area_error_falls_like_h_squared",
                    "test_area_per_unit_cell_within_the_preset_tolerance[fine-1e-05]",
                    "test_corners_exact_and_the_lines_held[fine]", "test_hessian_index_is_zero[fine]"},
    "test_joints.py": {"test_every_interior_joint_has_its_welded_module_valence[IWP]",
                       "test_every_interior_joint_has_its_welded_module_valence[FRD]"},
    "test_io.py": {"test_the_obj_writer_is_byte_identical_to_the_plain_one[1]"},  # chunks of one row: a Python loop
    "test_k_cells.py": {"test_module_is_embedded", "test_cli_grows_the_default_preset"},
    "test_shell.py": {"test_the_thick_structure_is_one_closed_outward_wound_solid_of_volume_area_times_t",
                      "test_the_cells_of_k_thicken_into_closed_solids_too"},
    "test_soap.py": {"test_ten_times_and_100_iterations_after_convergence_change_nothing",
                     "test_d_lattice_has_no_interior_boundary_edge"},
}


@pytest.hookimpl(tryfirst=True)  # before -m deselects by the markers
def pytest_collection_modifyitems(config, items):
    here = os.path.dirname(os.path.abspath(__file__))
    for name in SLOW_MODULES | SLOW_TESTS.keys():
        if not os.path.isfile(os.path.join(here, name)):
            raise pytest.UsageError(f"tests/conftest.py marks {name} slow, and there is no such test file")
    slow = pytest.mark.slow
    for item in items:
        module = item.path.name
        if module in SLOW_MODULES:
            item.add_marker(slow)
        elif module in SLOW_TESTS:
            missing = [name for name in SLOW_TESTS[module] if not hasattr(item.module, name.split("[")[0])]
            if missing:
                raise pytest.UsageError(f"tests/conftest.py marks {module}::{missing[0]} slow, and there is no such test")
            if {getattr(item, "originalname", item.name), item.name} & SLOW_TESTS[module]:
                item.add_marker(slow)


_EXIT_STATUS = []


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Where Blender was loaded, end with pytest's verdict before Blender's exit-time destructors run.

    bpy 4.2.0 as a module segfaults in them (bpy_class_free, after Python is finalized) once an
    extension with property update callbacks was removed -- a minimal extension does the same, see
    test_install.blender_own_uninstall -- and so would turn a green run red.  Whether the extension
    itself leaves Blender able to exit cleanly is tested in test_install, in processes of their own.
    """
    import sys

    if "bpy" in sys.modules and _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS[-1])
