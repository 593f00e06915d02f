"""The Blender side under hostile input: validate fully then apply, never lose the grown
patch, every engine error a report, preset names with one rule."""

import json

import numpy as np
import pytest

import bpy  # noqa: I001
from blender_helpers import ROOT, add_surface, ext, extension, scene  # noqa: F401
from tpms_grower.core.model.settings import load_preset


def grown(steps=300, **kw):
    obj = add_surface(**kw)
    assert bpy.ops.tpms.grow(steps=steps) == {'FINISHED'}
    return obj


def props_dict(obj):
    return {k: getattr(obj.tpms, k) for k in obj.tpms.bl_rna.properties.keys() if k not in ("rna_type", "status")}


def preset(tmp_path, **changes):
    data = json.loads((ROOT / "presets/P-thesis.json").read_text())
    data.update(changes)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(data))
    return path


# --- 3, 8: validate fully, then apply; nothing clamped without a word ---------------------------------------
@pytest.mark.parametrize("changes, message", [
    ({"seed": 2**40}, "seed must be an integer in [0, 2.14748e+09]"),
    ({"level_step_cap": 2**31}, "level_step_cap must be an integer in [1, 100000]"),
    ({"k": 1e300}, "k must be a number in [1e-09, 1e+06]"),
    ({"length_levels": [], "length_rate": 0.999999}, "length_rate must be a number in [0.001, 0.999]"),
    ({"length_levels": [1.0]}, "larger than 0.5"),
])
def test_a_preset_out_of_range_is_refused_and_the_growth_goes_on(scene, tmp_path, changes, message):
    obj = grown()
    before, vertices, iteration = props_dict(obj), len(obj.data.vertices), ext("operators.registry").cached(obj).iteration
    with pytest.raises(RuntimeError, match=message.replace("[", r"\[").replace("+", r"\+")):
        bpy.ops.tpms.preset_apply(filepath=str(preset(tmp_path, **changes)))
    assert props_dict(obj) == before and len(obj.data.vertices) == vertices
    assert bpy.ops.tpms.grow(steps=10) == {'FINISHED'}
    assert ext("operators.registry").cached(obj).iteration == iteration + 10  # went on, not from the seed


def test_a_preset_that_fails_while_being_applied_changes_nothing(scene, tmp_path, monkeypatch):
    obj = grown()
    before, vertices = props_dict(obj), len(obj.data.vertices)
    presets = ext("operators.presets")
    real = presets.apply_settings

    def half_then_fail(props, settings):
        props.k = 77.0
        props.mode = 'SOAP'
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(presets, "apply_settings", half_then_fail)
    with pytest.raises(RuntimeError, match="disk on fire"):
        presets.apply_preset(obj, preset(tmp_path))
    monkeypatch.setattr(presets, "apply_settings", real)
    assert props_dict(obj) == before and len(obj.data.vertices) == vertices


# --- 4, 7: a stored state that cannot be read never loses the patch ------------------------------------------
def damage_meta(obj):
    obj["tpms_state_meta"] = "{not json"


def damage_length(obj):
    meta = json.loads(obj["tpms_state_meta"])
    meta["arrays"]["positions"][1][0] += 7  # the shape no longer matches the values
    obj["tpms_state_meta"] = json.dumps(meta)


def damage_engine(obj):
    values = np.array(obj["tpms_state"]["engine"], np.float64)
    values[:] = np.nan
    obj["tpms_state"]["engine"] = values


def damage_missing(obj):
    del obj["tpms_state"]["counters"]


def damage_constraint(obj):
    meta = json.loads(obj["tpms_state_meta"])
    n = meta["arrays"]["constraint"][1][0]
    obj["tpms_state"]["constraint"] = np.full(n, 99, np.int32)


def restored(obj, change):
    """The stored state's arrays changed by ``change(arrays)`` and stored again."""
    stored_state = ext("operators.stored_state")
    arrays, settings = stored_state.stored_snapshot(obj)
    change(arrays)
    stored_state.store_arrays(obj, arrays, settings.to_json_dict())


def damage_face_bits(obj):
    def change(arrays):
        arrays["on_faces"][arrays["kind"] == ext("core.model.cells").FACE] |= 1 << 30  # the cell has no face 30
    restored(obj, change)


def damage_counters(obj):
    def change(arrays):
        arrays["counters"][1:] = [5, 0, 0]  # level 6 of 6 with the net of level 4
    restored(obj, change)


def damage_history(obj):
    def change(arrays):  # 2,000,000 rows (224 MB), as many iterations: refused from its shape, never parsed
        arrays["history"] = np.broadcast_to(arrays["history"][-1], (2_000_000, arrays["history"].shape[1]))
        arrays["counters"][0] = 3_000_000
    restored(obj, change)


@pytest.mark.parametrize("damage", [damage_meta, damage_length, damage_engine, damage_missing, damage_constraint,
                                    damage_face_bits, damage_counters, damage_history])
def test_an_unreadable_stored_state_is_reported_and_the_mesh_is_kept(scene, damage):
    import time

    obj = grown()
    vertices = len(obj.data.vertices)
    ext("operators.cache").clear()  # as after reopening the file
    damage(obj)
    started = time.perf_counter()
    assert bpy.ops.tpms.grow(steps=5) == {'FINISHED'}
    assert time.perf_counter() - started < 20.0
    assert obj.tpms.status.startswith("the stored state could not be read")
    assert len(obj.tpms.status.splitlines()) == 1
    sim = ext("operators.registry").cached(obj)
    assert sim.level == 3, "went on at the level the mesh's spacing matches (the run was at level 4 of 6)"
    assert len(obj.data.vertices) >= vertices - 5, "continued from the mesh, not from the five-particle seed"
    assert sim.constraints.residuals(sim.state).max() <= 1e-9 * obj.tpms.size


def test_a_soap_mesh_with_quads_is_an_operator_report_not_a_traceback(scene):
    import bmesh

    obj = grown(steps=3, mode='SOAP')
    ext("operators.cache").clear()
    bm = bmesh.new()
    bm.from_mesh(obj.data)
    bm.edges.ensure_lookup_table()
    inner = [e for e in bm.edges if not e.is_boundary]
    bmesh.ops.dissolve_edges(bm, edges=inner[:3])
    bm.to_mesh(obj.data)
    bm.free()
    assert any(len(p.vertices) == 4 for p in obj.data.polygons)
    try:
        assert bpy.ops.tpms.grow(steps=3) == {'FINISHED'}
    except RuntimeError as exc:  # an operator's report: one line, no traceback
        assert "Traceback" not in str(exc) and len(str(exc).strip().splitlines()) == 1


@pytest.mark.parametrize("field, value, message", [
    ("length_levels", "1.0", "larger than 0.5"),
    ("extra_settings", "[1, 2]", "extra settings must be a JSON object"),
    ("extra_settings", "[" * 5000 + "]" * 5000, "extra settings are not JSON"),
])
def test_bad_properties_are_reports(scene, field, value, message):
    obj = grown(steps=50)
    setattr(obj.tpms, field, value)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.tpms.grow(steps=5)


def test_deep_and_huge_presets_are_refused(scene, tmp_path):
    add_surface()
    for name, text in (("deep.json", "[" * 100_000 + "]" * 100_000),
                       ("digits.json", '{"schema_version": 1, "seed": ' + "9" * 5000 + "}")):
        (tmp_path / name).write_text(text)
        with pytest.raises(RuntimeError, match=f"preset {name}: "):
            bpy.ops.tpms.preset_apply(filepath=str(tmp_path / name))


# --- 12: one schema, one name rule ---------------------------------------------------------------------
def test_preset_names_saving_and_deleting_follow_one_rule(scene):
    presets = ext("operators.presets")
    obj = add_surface()
    obj.tpms.k = 31.0
    assert bpy.ops.tpms.preset_save(name="  Mine\n") == {'FINISHED'}
    path = presets.user_dir() / "Mine.json"
    assert path.is_file() and [p.name for p in presets.user_paths()] == ["Mine.json"]
    assert load_preset(str(path))[1].k == 31.0  # the command line reads what Blender saved
    with pytest.raises(RuntimeError, match="tick Overwrite"):
        bpy.ops.tpms.preset_save(name="mine")
    obj.tpms.k = 32.0
    assert bpy.ops.tpms.preset_save(name="mine", overwrite=True) == {'FINISHED'}
    assert [p.name for p in presets.user_paths()] == ["mine.json"]
    with pytest.raises(RuntimeError, match="shipped preset"):
        bpy.ops.tpms.preset_save(name="p")
    assert presets.find_preset("P").parent == ext("core.model.settings").PRESET_DIR  # never shadowed
    assert bpy.ops.tpms.preset_apply(name="MINE") == {'FINISHED'} and obj.tpms.k == 32.0
    assert bpy.ops.tpms.preset_delete(name="MINE") == {'FINISHED'}
    assert presets.user_paths() == []


# --- library data: every operator refuses it in one line, in a process of its own (a crash fails) ----------
LINKED_SCRIPT = """  # after blender_with_extension's opening
import json
library, out = Path(sys.argv[1]), Path(sys.argv[2])
bpy.ops.tpms.add_surface(cell="P", mode="THESIS")
source = bpy.context.active_object.name
assert bpy.ops.tpms.grow(steps=50) == {"FINISHED"}
bpy.ops.wm.save_as_mainfile(filepath=str(library))
bpy.ops.wm.read_homefile(use_empty=True)
with bpy.data.libraries.load(str(library), link=True) as (data_from, data_to):
    data_to.objects = [source]
linked = data_to.objects[0]
bpy.context.scene.collection.objects.link(linked)
override = linked.override_create(remap_local_usages=False)  # a library override of its object, not its mesh
bpy.context.scene.collection.objects.link(override)
calls = {
    "grow": lambda: bpy.ops.tpms.grow(steps=200),
    "reset": lambda: bpy.ops.tpms.reset(),
    "revert_run": lambda: bpy.ops.tpms.revert_run(),
    "preset_apply": lambda: bpy.ops.tpms.preset_apply(name="P-thesis"),
    "bake": lambda: bpy.ops.tpms.bake(),
    "rationalize": lambda: bpy.ops.tpms.rationalize(standard_lengths=3),
    "export_parts": lambda: bpy.ops.tpms.export_parts(directory=str(out)),
    "bake_parts": lambda: bpy.ops.tpms.bake_parts(),
    "render_presentation": lambda: bpy.ops.tpms.render_presentation(filepath=str(out / "p.png"), engine="WORKBENCH",
                                                                    resolution=(32, 24)),
}
answers = {}
for which, obj in (("linked", linked), ("override", override)):
    bpy.context.view_layer.objects.active = obj
    for name, call in calls.items():
        try:
            answers[f"{which} {name}"] = f"ran: {call()}"
        except RuntimeError as exc:
            answers[f"{which} {name}"] = str(exc)
for obj in (linked, override):  # the display's and thickness's settings: the stack is the library's
    for name, value in (("display", "LATTICE"), ("weld", True), ("use_solidify", True), ("thickness", 0.05),
                        ("lattice_x", 3), ("mode", "SOAP")):
        setattr(obj.tpms, name, value)
    answers[f"{'linked' if obj == linked else 'override'} status"] = obj.tpms.status
answers["vertices"] = len(linked.data.vertices)
answers["written"] = sorted(p.name for p in out.iterdir())
bpy.ops.wm.save_as_mainfile(filepath=str(library.with_name("main.blend")))
bpy.ops.wm.open_mainfile(filepath=str(library.with_name("main.blend")))  # the load handler meets library data
bpy.context.view_layer.objects.active = next(o for o in bpy.data.objects if o.library is not None and o.tpms.is_surface)
try:
    answers["linked grow after reopening"] = f"ran: {bpy.ops.tpms.grow(steps=200)}"
except RuntimeError as exc:
    answers["linked grow after reopening"] = str(exc)
print("ANSWERS " + json.dumps(answers))
"""


def test_library_data_is_refused_by_every_operator_in_one_line(tmp_path):
    import subprocess
    import sys

    from run_helpers import blender_with_extension

    out = tmp_path / "out"
    out.mkdir()
    script = tmp_path / "linked.py"
    script.write_text(blender_with_extension(ROOT, "lk") + LINKED_SCRIPT)
    result = subprocess.run([sys.executable, str(script), str(tmp_path / "library.blend"), str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]  # a crash (SIGSEGV) fails here
    answers = json.loads(result.stdout.split("ANSWERS ", 1)[1])
    library, local = tmp_path / "library.blend", ": make it local (Object > Relations > Make Local) to change it"
    for key, answer in answers.items():
        if key.startswith("linked "):
            assert answer.endswith(f"'TPMS P' is linked from {library}{local}"), (key, answer)
        elif key.startswith("override "):
            assert answer.endswith(f"the mesh of 'TPMS P' is library data from {library}{local}"), (key, answer)
        else:
            continue
        assert len(answer.splitlines()) == 1 and "Traceback" not in answer, (key, answer)
    assert answers["written"] == [] and answers["vertices"] > 5  # nothing exported, the linked mesh untouched
    assert "Traceback" not in result.stderr, result.stderr[-3000:]


# --- tampered hidden properties: one line from every operator, the grown state kept ------------------------
def tamper_settings(obj, **values):
    meta = json.loads(obj["tpms_state_meta"])
    meta["settings"].update(values)
    obj["tpms_state_meta"] = json.dumps(meta)


@pytest.mark.parametrize("tamper, refused", [
    (lambda obj: setattr(obj.tpms, "exact_values", "[1, 2]"),
     "the exact values (a hidden property) are not a JSON object"),
    (lambda obj: setattr(obj.tpms, "exact_values", "[" * 100_000 + "]" * 100_000),
     "the exact values (a hidden property) are not JSON (preset text: nested 100000 deep"),
    (lambda obj: tamper_settings(obj, cell=5), ""),
    (lambda obj: tamper_settings(obj, size="abc"), ""),
], ids=["exact_values_a_list", "exact_values_deep", "stored_cell_a_number", "stored_size_text"])
def test_tampered_hidden_properties_are_one_line_and_keep_the_state(scene, tamper, refused):
    obj = grown()
    vertices = len(obj.data.vertices)
    ext("operators.cache").clear()  # as after reopening the file
    tamper(obj)
    for call in (lambda: bpy.ops.tpms.grow(steps=5), lambda: bpy.ops.tpms.bake(), lambda: bpy.ops.tpms.reset()):
        if refused:
            with pytest.raises(RuntimeError) as error:
                call()
            message = str(error.value)
            assert refused in message and len(message.strip().splitlines()) == 1 and "Traceback" not in message
            assert len(obj.data.vertices) == vertices
        else:  # the stored state is refused: the growth goes on from the mesh
            assert call() == {'FINISHED'}
            assert len(obj.tpms.status.splitlines()) == 1
            break
    if refused:  # a preset writes the exact values again
        assert bpy.ops.tpms.preset_apply(name="P-thesis") == {'FINISHED'}
        assert bpy.ops.tpms.grow(steps=5) == {'FINISHED'}
    else:
        assert obj.tpms.status.startswith("the stored state could not be read (its settings: ")
        assert len(obj.data.vertices) >= vertices - 5, "continued from the mesh, not from the five-particle seed"


def test_a_stored_run_resumes_under_settings_changed_since_it_was_saved(scene):
    obj = grown()
    sim = ext("operators.registry").cached(obj)
    iteration, level = sim.iteration, sim.level
    ext("operators.cache").clear()  # as after reopening a file saved after the schedule was changed
    levels = [float(v) for v in obj.tpms.length_levels.split(",")]
    levels[level] *= 0.9  # the running level's length changes: the springs take the new one
    obj.tpms.length_levels = ", ".join(repr(v) for v in levels)
    assert bpy.ops.tpms.grow(steps=5) == {'FINISHED'}
    sim = ext("operators.registry").cached(obj)
    assert not obj.tpms.status.startswith("the stored state could not be read"), obj.tpms.status
    assert (sim.iteration, sim.settings.levels()[level]) == (iteration + 5, levels[level])
