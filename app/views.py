"""What one browser tab sees its own way (issue 12): its view controls, charts, trail and camera.

The configuration of the simulation is shared by every tab (``server.gui``: a gain changed
in one tab shows in all). How a tab *looks at* it is that tab's alone: whether its camera
follows the vehicle, how long its trail is, the window of its charts. Those are
``client.gui`` / ``client.scene`` handles made when the tab connects
(``Dashboard._on_connect``) and dropped when it goes.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TabView:
    """One connected browser tab's own handles."""

    client: object  # viser ClientHandle
    controls: object  # app.panels.simulation.ViewControls: camera follow, trail length
    charts: object  # app.plots.TabCharts: window selector and charts
    trail: object  # the tab's trail (client.scene line segments)
    camera: object  # app.camera.TabCamera
    closed: bool = False  # the tab has gone: nothing more is sent to it

    @property
    def follows(self) -> bool:
        return bool(self.controls.follow.value)

    @property
    def trail_seconds(self) -> float:
        return self.controls.trail_seconds
