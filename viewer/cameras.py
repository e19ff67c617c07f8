"""Where the browsers' cameras look: at the vehicle, following it from where each user put
their camera (their orbit and zoom kept), or at a whole run; and a newly connected
browser's camera, aimed again until the page has settled its own.

viser keeps one camera per browser (client) and an initial camera for browsers yet to
connect; every camera here has Z_E up and a 50° field of view.
"""

from __future__ import annotations

import math
import time

import numpy as np
import viser

# For how long after a browser connects its camera is re-aimed until it shows the vehicle, s.
SETTLE_SECONDS = 20.0


def pixel_size(distance: float, height_px: int = 800, fov: float = math.radians(50.0)) -> float:
    """The size (m) one pixel covers at `distance` (m) from a camera of vertical field of
    view `fov` in a view `height_px` pixels high."""
    return 2.0 * distance * math.tan(fov / 2.0) / height_px


class Cameras:
    """The cameras of every browser of `server` on a vehicle of arm length l (m): `offset`
    is the default camera position from the vehicle, scaled with l. `on_connect` is the
    server's client-connect callback."""

    def __init__(self, server: viser.ViserServer, arm_length: float) -> None:
        self.server = server
        self.arm_length = float(arm_length)
        self.follow = True
        self.offset = np.array([-1.0, -1.8, 0.8]) * max(self.arm_length / 0.25, 0.4)
        # Where the vehicle was last shown (E-frame, m), None before the first sample.
        self.position: np.ndarray | None = None
        self._placed: set[int] = set()  # browsers whose camera has been aimed once
        # browser -> {"since": connected (monotonic s), "aimed": last aim, "far": its last
        # report looked away from the vehicle}, while its camera settles
        self._settling: dict[int, dict] = {}

    def frame(self, positions: np.ndarray) -> None:
        """Points every camera, and that of browsers yet to connect, at the whole run,
        and stops following the vehicle."""
        positions = np.asarray(positions, dtype=float)
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre = (lo + hi) / 2.0
        extent = max(float(np.max(hi - lo)), 8.0 * self.arm_length)
        offset = np.array([-0.55, -1.0, 0.55]) * (1.1 * extent + 1.0)
        self.follow = False
        self.aim_initial(centre, offset)
        for client in self.server.get_clients().values():
            self._aim(client, centre, offset)

    def look_at_vehicle(self, position) -> None:
        """Puts every camera at the default offset from the vehicle, and follows it."""
        position = np.asarray(position, dtype=float)
        self.follow = True
        self._placed.clear()
        self.aim_initial(position, self.offset)
        self.track(position)

    def aim_initial(self, look_at, offset) -> None:
        """The camera of browsers yet to connect: at look_at + offset, looking at look_at."""
        look_at = np.asarray(look_at, dtype=float)
        camera = self.server.initial_camera
        camera.look_at = tuple(look_at)
        camera.position = tuple(look_at + offset)
        camera.up = (0.0, 0.0, 1.0)
        camera.fov = math.radians(50.0)

    @staticmethod
    def _aim(client: viser.ClientHandle, look_at: np.ndarray, offset: np.ndarray) -> bool:
        """Moves one browser's camera; False while it has not reported its camera yet."""
        try:
            with client.atomic():
                client.camera.position = look_at + offset
                client.camera.look_at = look_at
        except (AssertionError, ValueError):
            return False
        return True

    def on_connect(self, client: viser.ClientHandle) -> None:
        # Aim a new browser's camera at the vehicle now, even while nothing moves (a paused
        # run), and again whenever it reports looking elsewhere while it settles.
        client_id = client.client_id
        self._settling[client_id] = {"since": time.monotonic(), "aimed": -math.inf, "far": True}
        client.camera.on_update(lambda camera: self._on_camera_report(client_id, camera))
        self.settle()

    def _on_camera_report(self, client_id: int, camera) -> None:
        state = self._settling.get(client_id)
        if state is not None and self.position is not None:
            distance = np.linalg.norm(camera.look_at - self.position)
            state["far"] = bool(distance >= 2.0 * self.arm_length)

    def settle(self) -> None:
        """For SETTLE_SECONDS after a browser connects, aims its camera at the vehicle
        whenever the camera it reports looks elsewhere: a page still setting up its own
        initial camera (seconds, on a software renderer) can overwrite the first aim.
        Called on connect and by the playback and live loops every frame."""
        if not self._settling:
            return
        now = time.monotonic()
        clients = self.server.get_clients()
        for client_id, state in list(self._settling.items()):
            client = clients.get(client_id)
            if client is None or not self.follow or now - state["since"] > SETTLE_SECONDS:
                self._settling.pop(client_id, None)
            elif state["far"] and self.position is not None and now - state["aimed"] > 0.5:
                if self._aim(client, self.position, self.offset):
                    state["aimed"] = now
                    state["far"] = False  # until the browser reports otherwise
                    self._placed.add(client_id)

    def track(self, position: np.ndarray) -> None:
        """Keeps every camera looking at the vehicle from where its user put it: the
        camera's offset from its target (the user's orbit and zoom) is kept, the target
        moves with the vehicle. A browser seen for the first time gets the default offset."""
        self.position = position
        if not self.follow:
            return
        for client_id, client in self.server.get_clients().items():
            if client_id in self._placed:
                try:
                    offset = client.camera.position - client.camera.look_at
                except AssertionError:
                    continue
                self._aim(client, position, offset)
            elif self._aim(client, position, self.offset):
                self._placed.add(client_id)
