"""Where the vehicle has been, as few line segments as the screen needs: Ramer-Douglas-Peucker
decimation to a tolerance, a played run's trail to each sample (`Trail`, the whole path
decimated once) and a live flight's growing trail (`GrowingTrail`, only its newest stretch
decimated anew)."""

from __future__ import annotations

import numpy as np

# Most trail vertices sent per update: a long live flight is thinned to this many.
MAX_TRAIL_POINTS = 2000
# Most vertices of a run's faint whole path: a run longer than that at half a pixel (a
# tumbling flight of minutes, kilometres long) is decimated to a coarser tolerance, the
# smallest power of two times the trail's that keeps this many at most. Thousands of
# segments, most of them far off and overdrawing each other, cost a software renderer
# more than the rest of the scene.
MAX_PATH_POINTS = 200


def decimate(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the points of a polyline to keep so that every point lies within
    `tolerance` of the polyline through the kept ones (Ramer-Douglas-Peucker); the first
    and last are always kept, and a point is dropped only if its distance to the chord
    between its kept neighbours is at most `tolerance`."""
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = points[i], points[j]
        inner = points[i + 1:j]
        chord = b - a
        length_sq = float(chord @ chord)
        if length_sq == 0.0:
            distance = np.linalg.norm(inner - a, axis=1)
        else:
            # distance to the segment a-b (not the infinite line: a trail may turn back)
            u = np.clip((inner - a) @ chord / length_sq, 0.0, 1.0)
            distance = np.linalg.norm(inner - (a + u[:, None] * chord), axis=1)
        k = int(np.argmax(distance))
        if distance[k] > tolerance:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return np.flatnonzero(keep)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(N-1, 2, 3) segments joining consecutive points; one degenerate segment for N < 2."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) < 2:
        p = points[0] if len(points) else np.zeros(3, dtype=np.float32)
        return np.stack([p, p])[None]
    return np.stack([points[:-1], points[1:]], axis=1)


def trail_segments(points: np.ndarray, tolerance: float | None = None) -> np.ndarray:
    """The segments of a polyline, decimated to `tolerance` (m) when given, else thinned
    evenly to MAX_TRAIL_POINTS."""
    points = np.asarray(points, dtype=np.float32)
    if tolerance is not None:
        points = points[decimate(points, tolerance)]
    elif len(points) > MAX_TRAIL_POINTS:
        keep = np.unique(np.linspace(0, len(points) - 1, MAX_TRAIL_POINTS).astype(int))
        points = points[keep]
    return polyline_segments(points)


class GrowingTrail:
    """A trail that grows a few samples at a time (a live flight), decimated to
    `tolerance` without decimating it all again every frame: points that decimation has
    settled are kept, and only the stretch after the last of them is decimated anew."""

    def __init__(self, tolerance: float, limit: int = MAX_TRAIL_POINTS) -> None:
        self.tolerance = float(tolerance)
        self.limit = limit
        self.reset()

    def reset(self) -> None:
        self.head = np.empty((0, 3))  # settled vertices
        self.pending = np.empty((0, 3))  # samples from the last settled one on
        self.seen = 0

    def update(self, positions: np.ndarray, count: int) -> np.ndarray:
        """The trail's vertices, given the newest `positions` (oldest first) and `count`,
        the samples recorded since the flight (re)started."""
        if count < self.seen:
            self.reset()
        new = min(count - self.seen, len(positions))
        if new > 0:
            self.pending = np.vstack([self.pending, np.asarray(positions, float)[-new:]])
        self.seen = count
        kept = decimate(self.pending, self.tolerance)
        if len(kept) > 2:
            # Settle all but the last two kept points; the stretch from the second-last
            # on may still change as samples come.
            self.head = np.vstack([self.head, self.pending[kept[:-2]]])[-self.limit:]
            self.pending = self.pending[kept[-2]:]
            kept = decimate(self.pending, self.tolerance)
        return np.vstack([self.head, self.pending[kept]])


# Kept points per chunk of a played trail's head (Trail.split).
TRAIL_CHUNK = 128


class Trail:
    """A run's trail up to each sample, decimated to `tolerance` without decimating the
    whole prefix every frame: the whole path is decimated once, and the trail to sample i
    is the kept points before i and the decimated stretch from the last of them to i."""

    def __init__(self, positions: np.ndarray, tolerance: float) -> None:
        self.positions = np.asarray(positions, dtype=float)
        self.tolerance = float(tolerance)
        self.kept = decimate(self.positions, self.tolerance)

    def points(self, i: int) -> np.ndarray:
        """The trail's vertices from the start to sample i."""
        head, tip = self.split(i)
        return np.vstack([head[:-1], tip])

    def split(self, i: int, chunk: int = TRAIL_CHUNK) -> tuple[np.ndarray, np.ndarray]:
        """The trail to sample i in two parts that meet at a vertex: the head, whole
        chunks of `chunk` kept points, which changes only every `chunk` kept points, and
        the tip from there to sample i, which changes every frame (so a frame re-sends
        fewer than `chunk` vertices however long the trail)."""
        i = int(np.clip(i, 0, len(self.positions) - 1))
        j = int(np.searchsorted(self.kept, i, side="right"))  # kept[:j] <= i
        start = int(self.kept[j - 1])
        tail = self.positions[start:i + 1]
        cut = (j - 1) // chunk * chunk  # kept[cut] ends the head, starts the tip
        head = self.positions[self.kept[:cut + 1]]
        tip = np.vstack([self.positions[self.kept[cut:j - 1]],
                         tail[decimate(tail, self.tolerance)]])
        return head, tip
