"""The 3D view's own panel (colour, visibility, layout, runs), its legend and layout."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

import numpy as np
import viser

from stripescan.control import DEFAULT_BAND_PX
from stripescan.viewer._colors import IN_BAND_RGB, NARROW_RGB, NO_VALUE_RGB, WIDE_RGB, run_color
from stripescan.viewer._live import LiveSurface
from stripescan.viewer._run import (
    COLOR_LABELS,
    LAYOUT_LABELS,
    MM,
    SIDE_BY_SIDE_GAP_MM,
    ColorBy,
    Layout,
    RunState,
)

_GREY = (int(NO_VALUE_RGB[0]), int(NO_VALUE_RGB[1]), int(NO_VALUE_RGB[2]))


class ViewerGui(LiveSurface):
    """The panel's widgets and what they change; the layout of the shown runs."""

    def _setup_scene(self, server: viser.ViserServer) -> None:
        server.scene.set_up_direction("+z")
        # No shadows: nothing here needs them, and each costs a render pass.
        server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        server.initial_camera.near = 0.001
        server.initial_camera.far = 50.0
        server.initial_camera.fov = float(np.deg2rad(45.0))
        self._frame_camera(server, (-0.05, 0.05), (0.0, 0.07), (0.0, 0.02))

    def _setup_gui(self, server: viser.ViserServer) -> None:
        server.gui.configure_theme(dark_mode=True, show_logo=False, show_share_button=False,
                                   control_width="small")
        server.gui.set_panel_label("stripescan 3D view")
        self._color_dropdown = server.gui.add_dropdown(
            "Colour by", tuple(COLOR_LABELS), initial_value="Height",
            hint="Colour the points by height, by the stripe width of their frame, or by run",
        )
        self._wire_visibility(server)
        point_size = server.gui.add_slider(
            "Point size (mm)", min=0.1, max=2.0, step=0.1, initial_value=self._point_size_mm,
        )
        top_k = max(10, -(-self._points_ceiling // 10_000) * 10)  # the budget, up to 10 k
        max_shown = server.gui.add_slider(
            "Max points (k)", min=10, max=top_k, step=10, initial_value=top_k,
            hint="Most points drawn per run (at most the workstation's budget); "
                 "beyond it every k-th point is drawn",
        )
        self._legend = server.gui.add_html(self._legend_html())
        self._layout_dropdown = server.gui.add_dropdown(
            "Layout", tuple(LAYOUT_LABELS), initial_value="Overlay",
            hint="Overlay the shown runs, or place them side by side along x",
        )
        self._runs_folder = server.gui.add_folder("Runs shown")
        # Start as a bar: the view is small inside the operator UI; a click opens the panel.
        server.gui.main_panel.minimize()
        self._wire_display(self._color_dropdown, self._layout_dropdown, point_size, max_shown)

    def _wire_display(self, color_by: Any, layout: Any, point_size: Any, max_shown: Any) -> None:
        """What the colour, layout, point size and point budget widgets change."""

        @max_shown.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._max_points_shown = min(int(max_shown.value) * 1000, self._points_ceiling)
                if self._server is not None:
                    for run in self._runs.values():
                        self._flush(self._server, run)

        @layout.on_update
        def _(_: Any) -> None:
            with self._lock:
                if self._syncing_gui or self._server is None:
                    return
                self._show(self._server, list(self._shown), LAYOUT_LABELS[layout.value])

        @color_by.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._color_by = COLOR_LABELS[color_by.value]
                self._recolor_all()

        @point_size.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._point_size_mm = float(point_size.value)
                for run in self._runs.values():
                    for node in run.cloud_nodes:
                        node.point_size = self._point_size_mm * MM

    def _wire_visibility(self, server: viser.ViserServer) -> None:
        """The points, surface and reference checkboxes and what they show."""
        show_points = server.gui.add_checkbox("Points", True)
        show_surface = server.gui.add_checkbox("Surface mesh", True)
        show_reference = server.gui.add_checkbox(
            "Reference (true part)", True, hint="The part's true surface, faint",
        )

        @show_points.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_points = show_points.value
                for run in self._runs.values():
                    for node in run.cloud_nodes:
                        node.visible = self._show_points

        @show_surface.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_surface = show_surface.value
                for run in self._runs.values():
                    if run.surface is not None:
                        run.surface.visible = self._show_surface
                    for node, _, _ in run.live_patches:
                        node.visible = self._show_surface

        @show_reference.on_update
        def _(_: Any) -> None:
            with self._lock:
                self._show_reference = show_reference.value
                for run in self._runs.values():
                    if run.reference is not None:
                        run.reference.visible = self._show_reference

    def _on_run_toggled(self) -> None:
        """A run's checkbox in the viewer's own panel changed: show the checked runs."""
        with self._lock:
            if self._syncing_gui or self._server is None:
                return
            shown = [r.run_id for r in self._runs.values() if r.checkbox.value]
            self._show(self._server, shown, self._layout)

    def _sync_gui(self) -> None:
        """Make the run checkboxes and the layout dropdown match what is shown."""
        self._syncing_gui = True
        try:
            for run in self._runs.values():
                want = run.run_id in self._shown
                if run.checkbox is not None and run.checkbox.value != want:
                    run.checkbox.value = want
            if self._layout_dropdown is not None:
                label = next(k for k, v in LAYOUT_LABELS.items() if v == self._layout)
                if self._layout_dropdown.value != label:
                    self._layout_dropdown.value = label
        finally:
            self._syncing_gui = False

    def _legend_html(self) -> str:
        return legend_html(self._color_by, [self._runs[r] for r in self._shown if r in self._runs])

    def _update_legend(self) -> None:
        if self._legend is not None:
            self._legend.content = self._legend_html()

    def _recolor_all(self) -> None:
        server = self._server
        if server is None:
            return
        for run in self._runs.values():
            if run.chunks_m:
                run.dirty_from = 0
                self._flush(server, run)
            if run.surface_m is not None:
                self._send_surface(server, run)
            run.live_patches = [(self._send_live_patch(server, run, k, v, f), v, f)
                                for k, (_, v, f) in enumerate(run.live_patches)]
        self._update_legend()

    def _show(self, server: viser.ViserServer, shown: list[str], layout: Layout) -> None:
        self._shown = shown
        self._layout = layout
        x_mm = 0.0
        x_lo_mm, x_hi_mm, y_hi_mm, z_hi_mm = 0.0, 0.0, 0.0, 0.0
        for i, run_id in enumerate(shown):
            run = self._runs[run_id]
            half = run.size_mm[0] / 2.0
            if layout == "side_by_side" and i > 0:
                x_mm += half
            run.frame.position = ((x_mm + run.offset_mm[0]) * MM, run.offset_mm[1] * MM, 0.0)
            x_lo_mm = min(x_lo_mm, x_mm - half)
            x_hi_mm = max(x_hi_mm, x_mm + half)
            y_hi_mm = max(y_hi_mm, run.size_mm[1])
            z_hi_mm = max(z_hi_mm, run.z_range_mm[1])
            if layout == "side_by_side":
                x_mm += half + SIDE_BY_SIDE_GAP_MM
            run.label_node.visible = layout == "side_by_side" and len(shown) > 1
        for run_id, run in self._runs.items():
            run.frame.visible = run_id in shown
        if shown:
            x_range = (x_lo_mm * MM, x_hi_mm * MM)
            y_range = (0.0, y_hi_mm * MM)
            self._stage = server.scene.add_grid(
                "/stage", width=(x_hi_mm - x_lo_mm + 20.0) * MM, height=(y_hi_mm + 20.0) * MM,
                plane="xy", cell_size=10.0 * MM, section_size=50.0 * MM,
                cell_color=(70, 70, 70), section_color=(110, 110, 110),
                position=(sum(x_range) / 2.0, y_hi_mm / 2.0 * MM, -0.05 * MM),
                shadow_opacity=0.0,
            )
            self._frame_camera(server, x_range, y_range, (0.0, z_hi_mm * MM))
        self._update_legend()
        self._sync_gui()

    def _frame_camera(
        self,
        server: viser.ViserServer,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        z_range: tuple[float, float],
    ) -> None:
        """Point the initial and every connected client's camera at a box (metres)."""
        center = np.array([sum(x_range) / 2.0, sum(y_range) / 2.0, sum(z_range) / 2.0])
        extent = max(x_range[1] - x_range[0], y_range[1] - y_range[0], 1e-3)
        # From in front of the part (low y), above it: 45 deg vertical field of view.
        distance = 1.25 * extent
        direction = np.array([0.0, -0.75, 0.66])
        position = center + distance * direction / np.linalg.norm(direction)
        server.initial_camera.look_at = tuple(center)
        server.initial_camera.position = tuple(position)
        for client in server.get_clients().values():
            try:
                client.camera.position = tuple(position)
                client.camera.look_at = tuple(center)
            except (AssertionError, ValueError):
                # The client has not reported its camera yet; the initial camera applies.
                continue


def _swatch(rgb: tuple[int, int, int]) -> str:
    return (f'<span style="display:inline-block;width:10px;height:10px;'
            f'margin-right:4px;background:rgb{rgb}"></span>')


def legend_html(color_by: ColorBy, runs: Sequence[RunState]) -> str:
    """The legend of the colours of the shown runs' points (HTML).

    By width it gives each shown run's band (the runs with the same band share one
    entry); with no run shown, the default band.
    """
    style = 'style="font-size:12px;line-height:1.5;padding:2px 0"'
    if color_by == "height":
        lo, hi = runs[0].z_range_mm if runs else (0.0, 1.0)
        return (f'<div {style}>Height {lo:.1f} mm '
                f'<span style="display:inline-block;width:90px;height:10px;vertical-align:middle;'
                f'background:linear-gradient(90deg,#440154,#3b518b,#21908d,#5cc863,#fde725)">'
                f'</span> {hi:.1f} mm</div>')
    if color_by == "asw":
        bands = list(dict.fromkeys(r.band_px for r in runs)) or [DEFAULT_BAND_PX]
        entries = []
        for lo, hi in bands:
            who = [html.escape(r.label) for r in runs if r.band_px == (lo, hi)]
            head = f"{', '.join(who)}:<br>" if len(bands) > 1 else ""
            entries.append(f'{head}{_swatch(NARROW_RGB)}narrow &lt; {lo:g} px<br>'
                           f'{_swatch(IN_BAND_RGB)}in band {lo:g}-{hi:g} px<br>'
                           f'{_swatch(WIDE_RGB)}wide &gt; {hi:g} px<br>')
        return f'<div {style}>{"".join(entries)}{_swatch(_GREY)}unknown</div>'
    rows = [f"{_swatch(run_color(r.color_index))}{html.escape(r.label)}" for r in runs]
    return f'<div {style}>{"<br>".join(rows) or "no run shown"}</div>'
