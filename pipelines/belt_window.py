"""The tracking cycle's follow (its height and timing) and belt decisions: the reachable window's
end and when to stop the belt.

An open track must be picked before its object passes the end of the reachable window
(``LEAVE_MARGIN_M`` inside the zone's end, and inside what the arm reaches across the belt where the
track lies: PickPlanner.reach_end_m). Between follows the cycle asks whether any open track would
pass that end before the arm could have followed it (:meth:`BeltWindow._endangered`); if so the
belt stops, and runs again once none would (:meth:`BeltWindow._hold_the_line`). A cell that keeps
up with its arrivals never stops the belt.

A mixin of :class:`~pipelines.tracking_controller.TrackingController`: it uses the controller's
cell, tracks, planner and scenario (the follow's height and timing from ``grasp``).
"""

from __future__ import annotations

import numpy as np

from app.sim.gripper import FINGERTIP_BEYOND_TCP_M
from pipelines.belt_sync import smoothstep5
from pipelines.pick_controller import ZONE_AHEAD_M, ZONE_BEHIND_M

CLOSE_S = 0.15  # how long closing takes, for planning (measured: 0.07-0.2 s)
LEAVE_MARGIN_M = 0.05  # the whole follow must end this far inside the reachable window


class BeltWindow:
    # -- a follow's height and timing ------------------------------------------------------------------------
    def _descend_s(self) -> float:
        g = self.scenario.grasp
        return 15.0 / 8.0 * g.approach_height_m / g.descend_speed_mps

    def _lift_s(self) -> float:
        return self._descend_s()

    def _follow_s(self) -> float:
        """A follow's duration [s]: descend, close, lift."""
        return self._descend_s() + CLOSE_S + self._lift_s()


    def _approach_height(self, grasp, Tg) -> float:
        """The TCP's height above the grasp pose before the descend: the finger tips
        ``approach_height_m`` above the object's top."""
        return max(0.0, grasp.top_z_m + FINGERTIP_BEYOND_TCP_M - Tg[2, 3]) + self.scenario.grasp.approach_height_m

    def _profile(self, start_m: float, end_m: float, duration_s: float) -> np.ndarray:
        n = max(1, int(round(duration_s / self.cell.time_step_s)))
        return start_m + (end_m - start_m) * smoothstep5(np.arange(1, n + 1) / n)

    # -- the window and the belt ------------------------------------------------------------------
    def _hold_the_line(self, lead_s: float) -> None:
        """Decide the belt, between follows: stop it when an open track would leave the reachable
        window before the arm, ``lead_s`` from now, could have picked it (the cell cannot keep up
        with the arrivals), run it otherwise."""
        cell = self.cell
        endangered = self._endangered(lead_s)
        if endangered and cell.belt_running:
            cell.belt_stop()
        elif not endangered and not cell.belt_running:
            cell.belt_start()

    def _endangered(self, lead_s: float, passed_over=None) -> bool:
        """Whether an open track would pass the end of its window (:meth:`_window_end`) by the end
        of a follow that starts ``lead_s`` from now, were the belt running; with ``passed_over``
        (the track chosen instead), only the tracks downstream of it, which the choice passed over
        (those behind it the stop after its lift still holds). One already past its window's end is
        out of reach and let go."""
        cell = self.cell
        travel, _ = cell.encoder.read()
        ahead = cell.belt.speed_mps * (lead_s + self._follow_s())
        chosen = -np.inf if passed_over is None else cell.belt.along(passed_over.T_base_tcp(travel)[:3, 3])
        for t in self.tracks.open_tracks():
            along = cell.belt.along(t.T_base_tcp(travel)[:3, 3])
            if t is not passed_over and along > chosen and along <= self._window_end(t, travel) < along + ahead:
                return True
        return False

    def _window_end(self, track, travel_m: float) -> float:
        """How far downstream [m] a follow on ``track`` may end: LEAVE_MARGIN_M inside the reachable
        window, and inside what the arm reaches across the belt where the track lies
        (PickPlanner.reach_end_m)."""
        return self._window_end_at(self.cell.belt.across(track.T_base_tcp(travel_m)[:3, 3]))

    def _window_end_at(self, across_m: float) -> float:
        reach = self.planner.reach_end_m(across_m, -ZONE_BEHIND_M, ZONE_AHEAD_M)
        return min(ZONE_AHEAD_M, reach) - LEAVE_MARGIN_M

    def _nearest_window_end(self) -> float:
        """The nearest end [m along] of the reachable window across the belt (:meth:`_window_end`
        on lines at its edges, quarters and centre, of those the arm reaches at all; -inf when
        it reaches none)."""
        w = self.cell.belt.width_m / 2
        ends = [self._window_end_at(a) for a in np.linspace(-w, w, 5)]
        reached = [e for e in ends if np.isfinite(e)]
        return min(reached) if reached else -np.inf
