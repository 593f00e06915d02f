"""``tpms.grow``: executed, exactly N solver steps; invoked from the viewport, a modal run on a timer.

The modal's logic is the plain class :class:`GrowSession` (one per run) so that it works without a
window: ``execute`` runs its ticks, and ``modal()`` only forwards events to it, which lets the tests
drive ``modal()`` with timer, key, navigation, Edit Mode and deleted-object events headless.

Each tick: find the object again (it may have been renamed, deleted or be in Edit Mode), check the
mesh is still what was written (a hand edit or an undo stops the run with a message), read the
settings (a change takes effect now), spend at most the time budget on solver steps, write the mesh
once, update the stack and the plots, show the figures.  Enter and Esc end the run keeping what it
grew (one undo step: Ctrl+Z goes back to before it; Revert Run does the same without undo), P
pauses; right-click and every navigation and selection event pass through.  The panel's Pause and
Stop buttons do what P and Enter do.
"""

from __future__ import annotations

import time
from dataclasses import replace

import bpy
from bpy.props import BoolProperty, IntProperty

from ..core.model.errors import GROWTH_ERRORS, SettingsError
from ..core.product.simulation import Simulation
from . import cache, registry, stack
from .bake import record_stage
from .converted import repair_converted
from .props_settings import kept_size, settings_from_props
from .stored_state import store_state
from .surface import GrowthOperator, SurfaceOperator, active_surface, figures, linked_duplicate_problem, \
    linked_duplicates, refresh

RUNNING: list["GrowSession"] = []
UI_INTERVAL = 0.2  # seconds between plot and figure updates of a live run
PAUSE_KEY = 'P'
PASS_THROUGH_TYPES = {'MIDDLEMOUSE', 'WHEELUPMOUSE', 'WHEELDOWNMOUSE', 'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE',
                      'LEFTMOUSE', 'TRACKPADPAN', 'TRACKPADZOOM', 'MOUSEROTATE', 'NDOF_MOTION'}


class GrowSession:
    """One run of the grower on one surface (modal or executed)."""

    def __init__(self, context, obj, timed: bool):
        repair_converted()  # a Convert or Apply since the last depsgraph update
        settings = settings_from_props(obj.tpms)
        self.sim, self.message = registry.load_simulation(obj, settings)
        self.uid = obj.tpms.uid  # after loading: a duplicated surface gets its own there
        self.name = obj.name
        self.before = self.sim.snapshot()
        self.before_settings = self.sim.settings
        cache.put(self.uid, "before_run", (self.before_settings, self.before))
        self.timed = timed
        self.paused = False
        self.stopped_reason = ""
        self.ticks = 0
        self.timer = None
        self.window_manager = None
        self.last_text = ""
        self.last_ui = 0.0
        self.stop_requested = False
        self.level_costs = (-1, 0.0)  # (level, its longest iteration so far, seconds)

    # --- ticks --------------------------------------------------------------------------------
    def object(self):
        obj = registry.find_object(self.uid, self.name)
        if obj is not None:
            self.name = obj.name
        return obj

    def tick(self, steps: int | None = None, check: bool = True) -> str:
        """One tick.  Returns 'RUNNING', 'PAUSED', 'FINISHED' or 'STOPPED' (then ``self.message`` says why)."""
        if self.stopped_reason:
            self.message = self.stopped_reason
            return 'STOPPED'
        obj = self.object()
        if obj is None:
            self.message = "the surface was deleted: growth stopped"
            return 'STOPPED'
        if obj.mode == 'EDIT':
            self.message = "paused while the surface is in Edit Mode"
            return 'PAUSED'
        if self.paused:
            return 'PAUSED'
        if check and not registry.mesh_matches_written(obj, self.sim):
            self.message = ("the mesh no longer matches the growth (edited by hand, or undo): stopped; "
                            "Grow continues from the mesh, Reset starts again from the seed")
            return 'STOPPED'
        shared = linked_duplicate_problem(obj)
        if shared:  # duplicated linked while it grew: stopped before the shared mesh is written again
            self.message = shared
            return 'STOPPED'
        try:
            settings = settings_from_props(obj.tpms)
        except GROWTH_ERRORS as exc:
            self.message = f"settings: {exc}"
            return 'STOPPED'
        sim = self.sim
        if (settings.cell, settings.mode) != (sim.settings.cell, sim.settings.mode):
            self.message = "cell or mode changed: press Reset to grow the new surface"
            return 'STOPPED'
        if settings != sim.settings:  # another cell size too: the same run, scaled (the tick writes it)
            self.sim = sim = sim.with_settings(settings)
            registry.remember(self.uid, sim)
        # soap levels are few and each a stage of the surface: recorded as each ends; the thesis's
        # every record_every ticks
        at_level_ends = obj.tpms.record_stages and sim.settings.mode == "soap"
        try:
            deadline = None if steps is not None else time.perf_counter() + obj.tpms.time_budget / 1000.0
            done, wanted = 0, obj.tpms.substeps if steps is None else steps
            while done < wanted and not sim.finished and (deadline is None or done == 0
                                                          or time.perf_counter() + self.next_cost(sim) <= deadline):
                level, started = sim.level, time.perf_counter()
                done += sim.step(1)
                self.cost_was(level, time.perf_counter() - started)
                if at_level_ends and sim.level != level:
                    record_stage(obj, sim)
        except GROWTH_ERRORS as exc:  # the simulation kept a valid state: show it, store it, say so
            self.message = str(exc)
            self.write(obj)
            store_state(obj, self.sim)
            obj.tpms.status = self.message
            return 'STOPPED'
        self.ticks += 1
        if steps is None:  # a live tick writes the mesh; an executed run writes once at the end
            self.write(obj, force=False)
        if obj.tpms.record_stages and not at_level_ends and self.ticks % obj.tpms.record_every == 0:
            record_stage(obj, sim)
        if sim.finished:
            self.message = "growth finished: the schedule reached its target"
            return 'FINISHED'
        return 'RUNNING'

    def next_cost(self, sim) -> float:
        """What the next iteration may take, for a live tick that starts none that would overrun its
        budget: the longest of its level so far (a level mixes short Newton steps with refactorizations
        and remeshing steps several times longer), unknown (infinite) at a level's start, where the net
        has just been refined."""
        level, longest = self.level_costs
        return longest if level == sim.level else float("inf")

    def cost_was(self, level: int, seconds: float) -> None:
        known, longest = self.level_costs
        self.level_costs = (level, max(longest, seconds) if known == level else seconds)

    def write(self, obj, force: bool = True) -> None:
        """The mesh (and the stack) every time; plots and figures at most every UI_INTERVAL seconds live."""
        registry.write(obj, self.sim)
        now = time.perf_counter()
        if force or self.sim.finished or now - self.last_ui >= UI_INTERVAL:
            self.last_ui = now
            refresh(obj, self.sim)
            self.last_text = figures(self.sim)
            obj.tpms.status = self.last_text
        else:
            stack.update_stack(obj, len(self.sim.state.triangles))

    def run_steps(self, steps: int) -> str:
        """Exactly ``steps`` solver iterations (fewer when the growth finishes), in ticks of ``substeps``."""
        obj = self.object()
        per_tick = max(1, obj.tpms.substeps)
        left = steps
        result = 'RUNNING'
        while left > 0:
            start = self.sim.iteration
            result = self.tick(min(per_tick, left), check=left == steps)
            left -= self.sim.iteration - start
            if result != 'RUNNING' or self.sim.iteration == start:
                break
        obj = self.object()
        if obj is not None and result != 'STOPPED':
            self.write(obj)
            store_state(obj, self.sim)
        return result

    # --- ending ---------------------------------------------------------------------------------
    def keep(self) -> None:
        """Store the run's exact state with the object -- in Edit Mode too (the mesh shown is the one
        written before it; an edit made there is noticed by the next Grow) -- and with every linked
        duplicate made while it ran (they show the same mesh)."""
        obj = self.object()
        if obj is not None:
            try:
                if obj.mode == 'EDIT' or registry.mesh_matches_written(obj, self.sim):
                    for each in (obj, *linked_duplicates(obj)):
                        store_state(each, self.sim)
            except ReferenceError:
                pass

    def stop(self, reason: str) -> None:
        """Stop from outside (file load, add-on disabled): the next event ends the run."""
        self.stopped_reason = reason
        self.remove_timer()

    def remove_timer(self) -> None:
        if self.timer is not None and self.window_manager is not None:
            try:
                self.window_manager.event_timer_remove(self.timer)
            except (ReferenceError, ValueError, RuntimeError):
                pass
        self.timer = None

    def end(self, context) -> None:
        self.remove_timer()
        if self in RUNNING:
            RUNNING.remove(self)
        for call in (lambda: context.area.header_text_set(None), lambda: context.workspace.status_text_set(None)):
            try:
                call()
            except (AttributeError, ReferenceError, RuntimeError, TypeError):
                pass

    def show(self, context) -> None:
        for call in (lambda: context.area.header_text_set(self.last_text),
                     lambda: context.workspace.status_text_set(self.last_text)):
            try:
                call()
            except (AttributeError, ReferenceError, RuntimeError, TypeError):
                pass

    # --- events -------------------------------------------------------------------------------
    def handle(self, context, event, report) -> set:
        """The modal's event handling; ``report(level, message)`` as Operator.report."""
        try:
            return self._handle(context, event, report)
        except ReferenceError:
            self.end(context)
            report({'WARNING'}, "the surface went away (file load or undo): growth stopped")
            return {'CANCELLED'}

    def _handle(self, context, event, report) -> set:
        if self.stopped_reason:
            self.end(context)
            report({'WARNING'}, self.stopped_reason)
            return {'CANCELLED'}
        if self.stop_requested:  # the panel's Stop: as Enter
            return self.finish(context, report)
        kind, value = event.type, event.value
        if kind == 'TIMER':
            result = self.tick()
            if result == 'STOPPED':
                self.keep()
                self.end(context)
                report({'WARNING'}, self.message)
                obj = self.object()
                if obj is not None:
                    obj.tpms.status = self.message
                return {'CANCELLED'}
            if result == 'FINISHED':
                self.keep()
                self.end(context)
                report({'INFO'}, f"{self.message}; {self.last_text}")
                return {'FINISHED'}
            if result == 'PAUSED':
                self.last_text = f"TPMS paused ({self.message or 'press P to continue'})"
                self.message = ""
            self.show(context)
            return {'RUNNING_MODAL'}
        if value != 'PRESS':
            return {'PASS_THROUGH'}
        if kind in {'RET', 'NUMPAD_ENTER', 'ESC'}:
            return self.finish(context, report)
        if kind == PAUSE_KEY:
            self.toggle_pause(context)
            return {'RUNNING_MODAL'}
        return {'PASS_THROUGH'}

    def finish(self, context, report) -> set:
        """End the run keeping what it grew (the operator's one undo step)."""
        self.keep()
        self.end(context)
        obj = self.object()
        text = f"growth kept: {figures(self.sim)}"
        if obj is not None:
            obj.tpms.status = text
        report({'INFO'}, text + " (Ctrl+Z or Revert Run goes back to before the run)")
        return {'FINISHED'}

    def toggle_pause(self, context=None) -> None:
        self.paused = not self.paused
        self.last_text = "TPMS paused: P continues, Enter or Esc keeps" if self.paused else self.last_text
        if context is not None:
            self.show(context)


def stop_all(reason: str) -> None:
    """Stop every run from outside (file load, the add-on disabled), each keeping its state first."""
    for session in list(RUNNING):
        try:
            session.keep()
        except ReferenceError:  # the file is already going away
            pass
        session.stop(reason)


def stop_runs(obj, reason: str) -> None:
    """Stop the run of a surface whose growth the extension itself replaces (a reset, a preset): its
    next event ends it saying ``reason``, not that the mesh was edited by hand."""
    for session in RUNNING:
        if session.uid == obj.tpms.uid:
            session.stop(f"{reason}: growth stopped")


def running_session(obj) -> GrowSession | None:
    return next((s for s in RUNNING if obj is not None and s.uid == obj.tpms.uid), None)


def revert_run(obj) -> Simulation:
    """The surface back at the state from before its last run (mesh and exact state), without undo."""
    before = cache.get(obj.tpms.uid, "before_run")
    if before is None:
        raise SettingsError("no run to revert since the file was opened")
    settings, snapshot = before
    sim = Simulation.from_snapshot(settings, snapshot)
    size = kept_size(obj.tpms)
    if size != sim.size:  # resized since: the state from before the run at the surface's size now
        sim = sim.with_settings(replace(settings, size=size))
    registry.remember(obj.tpms.uid, sim)
    registry.write(obj, sim, force_topology=True)
    store_state(obj, sim)
    refresh(obj, sim)
    obj.tpms.status = f"reverted to the state from before the run: {figures(sim)}"
    return sim


class TPMS_OT_grow(GrowthOperator, bpy.types.Operator):
    """Grow the active TPMS surface: live in the viewport (Enter or Esc stops and keeps what grew, P pauses), or exactly N steps from a script"""

    bl_idname = "tpms.grow"
    bl_label = "Grow"
    bl_options = {'REGISTER', 'UNDO'}

    steps: IntProperty(name="Steps", default=100, min=1, max=10_000_000,
                       description="Solver iterations to run when executed from a script (iterations)")
    live: BoolProperty(options={'HIDDEN', 'SKIP_SAVE'}, description="Started from the viewport (a live run)")

    def draw(self, context):  # the redo panel: Steps mean something only for a scripted run
        if not self.live:
            self.layout.prop(self, "steps")

    def execute(self, context):
        obj = active_surface(context)
        try:
            session = GrowSession(context, obj, timed=False)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc, obj)
        warning = session.message
        if warning:
            self.report({'WARNING'}, warning)
        result = session.run_steps(self.steps)
        if result == 'STOPPED':
            self.report({'ERROR'}, session.message)
            return {'CANCELLED'}
        if warning:  # the status line keeps saying what happened to the stored state
            obj.tpms.status = f"{warning}; {obj.tpms.status}"
        self.report({'INFO'}, figures(session.sim))
        return {'FINISHED'}

    def invoke(self, context, event):
        if context.window is None or bpy.app.background:
            return self.execute(context)
        obj = active_surface(context)
        if running_session(obj) is not None:
            self.report({'WARNING'}, "this surface is already growing")
            return {'CANCELLED'}
        self.live = True
        try:
            session = GrowSession(context, obj, timed=True)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc)
        if session.message:
            self.report({'WARNING'}, session.message)
        wm = context.window_manager
        session.window_manager = wm
        session.timer = wm.event_timer_add(obj.tpms.tick_interval, window=context.window)
        self._session = session
        RUNNING.append(session)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        return self._session.handle(context, event, self.report)

    def cancel(self, context):
        session = getattr(self, "_session", None)
        if session is not None:
            session.end(context)


class TPMS_OT_grow_pause(SurfaceOperator, bpy.types.Operator):
    """Pause the running growth of the active surface, or resume it (as P in the viewport)"""

    bl_idname = "tpms.grow_pause"
    bl_label = "Pause / Resume"

    @classmethod
    def poll(cls, context):
        return running_session(active_surface(context)) is not None

    def execute(self, context):
        session = running_session(active_surface(context))
        session.toggle_pause()
        self.report({'INFO'}, "growth paused" if session.paused else "growth resumed")
        return {'FINISHED'}


class TPMS_OT_grow_stop(SurfaceOperator, bpy.types.Operator):
    """Stop the running growth of the active surface, keeping what it grew (as Enter in the viewport)"""

    bl_idname = "tpms.grow_stop"
    bl_label = "Stop"

    @classmethod
    def poll(cls, context):
        return running_session(active_surface(context)) is not None

    def execute(self, context):
        running_session(active_surface(context)).stop_requested = True  # the run ends at its next event
        return {'FINISHED'}


class TPMS_OT_revert_run(GrowthOperator, bpy.types.Operator):
    """Return the active surface to the state from before its last run (as Ctrl+Z, without undo)"""

    bl_idname = "tpms.revert_run"
    bl_label = "Revert Run"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = active_surface(context)
        return (super().poll(context) and running_session(obj) is None
                and cache.get(obj.tpms.uid, "before_run") is not None)

    def execute(self, context):
        obj = active_surface(context)
        try:
            revert_run(obj)
        except GROWTH_ERRORS as exc:
            return self.refuse(exc, obj)
        self.report({'INFO'}, obj.tpms.status)
        return {'FINISHED'}


classes = (TPMS_OT_grow, TPMS_OT_grow_pause, TPMS_OT_grow_stop, TPMS_OT_revert_run)
