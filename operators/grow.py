"""``tpms.grow``: executed, exactly N solver steps; invoked from the viewport, a modal run on a timer.

The modal's logic is the plain class :class:`GrowSession` (one per run) so that it works without a
window: ``execute`` runs its ticks, and ``modal()`` only forwards events to it, which lets the tests
drive ``modal()`` with timer, key, navigation, Edit Mode and deleted-object events headless.

Each tick: find the object again (it may have been renamed, deleted or be in Edit Mode), check the
mesh is still what was written (a hand edit or an undo stops the run with a message), read the
settings (a change takes effect now), spend at most the time budget on solver steps, write the mesh
once, update the stack and the plots, show the figures.  Enter finishes (one undo step), Esc or
right-click restores the state from before the run, P pauses.
"""

from __future__ import annotations

import time

import bpy
from bpy.props import IntProperty

from ..core.errors import GROWTH_ERRORS
from ..core.simulation import Simulation
from . import registry, stack
from .bake import record_stage
from .props_settings import settings_from_props
from .stored_state import store_state
from .surface import SurfaceOperator, active_surface, figures, refresh

RUNNING: list["GrowSession"] = []
UI_INTERVAL = 0.2  # seconds between plot and figure updates of a live run
PAUSE_KEY = 'P'
PASS_THROUGH_TYPES = {'MIDDLEMOUSE', 'WHEELUPMOUSE', 'WHEELDOWNMOUSE', 'MOUSEMOVE', 'INBETWEEN_MOUSEMOVE',
                      'LEFTMOUSE', 'TRACKPADPAN', 'TRACKPADZOOM', 'MOUSEROTATE', 'NDOF_MOTION'}


class GrowSession:
    """One run of the grower on one surface (modal or executed)."""

    def __init__(self, context, obj, timed: bool):
        self.uid = registry.ensure_uid(obj)
        self.name = obj.name
        settings = settings_from_props(obj.tpms)
        self.sim, self.message = registry.load_simulation(obj, settings)
        self.before = self.sim.snapshot()
        self.before_settings = self.sim.settings
        self.timed = timed
        self.paused = False
        self.stopped_reason = ""
        self.ticks = 0
        self.timer = None
        self.window_manager = None
        self.last_text = ""
        self.last_ui = 0.0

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
        try:
            settings = settings_from_props(obj.tpms)
        except GROWTH_ERRORS as exc:
            self.message = f"settings: {exc}"
            return 'STOPPED'
        sim = self.sim
        if (settings.cell, settings.size, settings.mode) != (sim.settings.cell, sim.size, sim.settings.mode):
            self.message = "cell, size or mode changed: press Reset to grow the new surface"
            return 'STOPPED'
        if settings != sim.settings:
            self.sim = sim = sim.with_settings(settings)
            registry.remember(self.uid, sim)
        try:
            if steps is not None:
                sim.step(steps)
            else:
                budget = obj.tpms.time_budget / 1000.0
                start = time.perf_counter()
                done = 0
                while done < obj.tpms.substeps and not sim.finished and time.perf_counter() - start < budget:
                    done += sim.step(1)
        except GROWTH_ERRORS as exc:
            self.message = str(exc)
            return 'STOPPED'
        self.ticks += 1
        if steps is None:  # a live tick writes the mesh; an executed run writes once at the end
            self.write(obj, force=False)
        if obj.tpms.record_stages and self.ticks % obj.tpms.record_every == 0:
            record_stage(obj, sim)
        if sim.finished:
            self.message = "growth finished: the schedule reached its target"
            return 'FINISHED'
        return 'RUNNING'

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
        obj = self.object()
        if obj is not None and obj.mode != 'EDIT':
            try:
                if registry.mesh_matches_written(obj, self.sim):
                    store_state(obj, self.sim)
            except ReferenceError:
                pass

    def restore(self) -> None:
        """Back to the state from before the run (mesh and exact state)."""
        obj = self.object()
        sim = Simulation.from_snapshot(self.before_settings, self.before)
        self.sim = sim
        registry.remember(self.uid, sim)
        if obj is not None and obj.mode != 'EDIT':
            registry.write(obj, sim, force_topology=True)
            store_state(obj, sim)
            refresh(obj, sim)
            obj.tpms.status = "growth cancelled: restored the state from before the run"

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
        if kind in {'ESC', 'RIGHTMOUSE'}:
            self.restore()
            self.end(context)
            report({'INFO'}, "growth cancelled: restored the state from before the run")
            return {'CANCELLED'}
        if kind in {'RET', 'NUMPAD_ENTER'}:
            self.keep()
            self.end(context)
            report({'INFO'}, f"growth kept: {figures(self.sim)}")
            return {'FINISHED'}
        if kind == PAUSE_KEY:
            self.paused = not self.paused
            self.last_text = "TPMS paused: P continues, Enter keeps, Esc cancels" if self.paused else self.last_text
            self.show(context)
            return {'RUNNING_MODAL'}
        return {'PASS_THROUGH'}


def stop_all(reason: str) -> None:
    for session in list(RUNNING):
        session.stop(reason)


class TPMS_OT_grow(SurfaceOperator, bpy.types.Operator):
    """Grow the active TPMS surface: live in the viewport (Enter keeps, Esc cancels, P pauses), or exactly N steps from a script"""

    bl_idname = "tpms.grow"
    bl_label = "Grow"
    bl_options = {'REGISTER', 'UNDO'}

    steps: IntProperty(name="Steps", default=100, min=1, max=10_000_000,
                       description="Solver iterations to run when executed from a script (iterations)")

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
        for running in RUNNING:
            if running.uid == obj.tpms.uid:
                self.report({'WARNING'}, "this surface is already growing")
                return {'CANCELLED'}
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


classes = (TPMS_OT_grow,)
