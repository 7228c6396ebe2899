"""The obstacle memory (``DWAConfig.memory_s``; not in the paper): the solid LiDAR returns of recent
scans, kept in the odometry frame, for the planner's V_a and the model's memory row."""

from __future__ import annotations

import math

import numpy as np

from graspe.interfaces import LidarScan
from graspe.planner.config import DWAConfig
from graspe.planner.geometry import nearest_column, to_footprint, to_odometry


class ObstacleMemory:
    """The solid obstacle returns of recent scans, kept in the odometry frame (``DWAConfig.memory_s``),
    to fill the LiDAR's blind zone.

    A remembered return joins the current scan's obstacles until a scan shows free space there: a
    beam that passes its xy at or under its height and comes back beyond it (:meth:`seen_through`).
    A low rock stays, although the rings pass over it once the robot is near: on Spot the body hides
    the rings from -9 degrees down ahead of the sensor on its back, so a 0.3 m rock drops out of the
    scan about 2.5 m ahead, and a beam that gives no return (the body, a dropout) or stops short
    shows nothing. A trunk that is not there any more is cleared by the ground returns behind it.
    Where the scan sees the obstacle itself, its returns and the remembered ones overlap. The memory
    is a set of grid cells (``grid_cell_m``) with the newest return of each and the number of scans
    that saw one there; only cells seen solid in ``memory_confirm_scans`` scans count, so that the
    rare chance-solid return of foliage does not pile up, while a rock's cells are seen by scan after
    scan. Cells older than ``memory_s``, farther than ``memory_radius_m`` from the robot or seen
    through are dropped at each update, and none inside the body's outline is used (see
    :func:`obstacle_points`).
    """

    def __init__(self, config: DWAConfig, clear_margin_m: float = 0.1) -> None:
        self.config = config
        self.clear_margin_m = clear_margin_m
        self.clear()

    def __len__(self) -> int:
        return int(self._xyz.shape[0])

    def clear(self) -> None:
        """Forget every remembered return."""
        self._xyz, self._stamp, self._seen = np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
        self._last_scan_s = math.nan

    def seen_through(self, scan: LidarScan, local: np.ndarray) -> np.ndarray:
        """``(M,)`` whether ``scan`` shows free space at each of the ``(M, 3)`` footprint-frame
        returns ``local``: a beam of the return's azimuth column, at or below its elevation (so that
        it passes the return's xy at or under its height), came back more than ``clear_margin_m``
        beyond it. A beam that passes over the return (a low rock under the rings), one that gave no
        return (blocked by the robot's own body, or a dropout) or one that stopped short (something
        nearer hides it) shows nothing there."""
        sensor = (local - scan.mount.translation()) @ scan.mount.rotation()  # into the sensor frame
        dist = np.hypot(sensor[:, 0], sensor[:, 1])
        el = np.asarray(scan.elevation_rad, dtype=np.float64)
        col = nearest_column(scan.azimuth_rad, np.arctan2(sensor[:, 1], sensor[:, 0]))
        reach = np.cos(el)[:, None] * scan.ranges_m[:, col].astype(np.float64)  # (rings, M) horizontal
        under = el[:, None] <= np.arctan2(sensor[:, 2], dist)[None, :]
        with np.errstate(invalid="ignore"):  # NaN: no return, nothing seen
            beyond = reach > dist[None, :] + self.clear_margin_m
        return np.any(under & beyond, axis=0)

    def update(
        self, now_s: float, pose: tuple[float, float, float], scan: LidarScan | None,
        points: np.ndarray, solid: np.ndarray, height: np.ndarray, remember: bool = True,
    ) -> np.ndarray:
        """Remember this scan's solid returns; return the confirmed earlier ones it cannot see.

        Args:
            now_s: The observation's stamp [s].
            pose: The robot's odometry pose ``(x, y, yaw)`` at the observation.
            scan: The scan (``None``: no scan, nothing is seen through; a scan whose stamp was seen
                before adds nothing).
            points: ``(N, 2)`` this scan's obstacle returns, footprint frame [m].
            solid: ``(N,)`` which of them are solid.
            height: ``(N,)`` their heights [m].
            remember: Add this scan's returns (``False``: only forget and answer; a later call may
                still add the scan).

        Returns:
            ``(M, 2)`` the confirmed remembered returns outside the body's outline, footprint frame
            [m]. Those older than ``memory_s``, farther than ``memory_radius_m`` or seen through by
            this scan are forgotten first.
        """
        c = self.config
        local = np.column_stack([to_footprint(pose, self._xyz[:, :2]), self._xyz[:, 2]])
        keep = (now_s - self._stamp <= c.memory_s) & (np.hypot(local[:, 0], local[:, 1]) <= c.memory_radius_m)
        if scan is not None and local.shape[0]:
            keep &= ~self.seen_through(scan, local)  # seen free: forgotten
        self._xyz, self._stamp, self._seen = self._xyz[keep], self._stamp[keep], self._seen[keep]
        local = local[keep]
        outside = (np.abs(local[:, 0]) > 0.5 * c.footprint_length_m) | (
            np.abs(local[:, 1]) > 0.5 * c.footprint_width_m
        )
        use = (self._seen >= c.memory_confirm_scans) & outside
        earlier = np.ascontiguousarray(local[use, :2])
        if remember and scan is not None and scan.stamp_s != self._last_scan_s:
            self._last_scan_s = scan.stamp_s
            near = solid & (np.hypot(points[:, 0], points[:, 1]) <= c.memory_radius_m)
            new, z = points[near], height[near]
            world = np.column_stack([to_odometry(pose, new), z])
            _, one = np.unique(np.floor(world / c.grid_cell_m).astype(np.int64), axis=0, return_index=True)
            world = world[one]  # one return per cell and scan
            xyz = np.concatenate([world, self._xyz])
            stamp = np.concatenate([np.full(world.shape[0], scan.stamp_s), self._stamp])
            seen = np.concatenate([np.ones(world.shape[0], dtype=np.int64), self._seen])
            cells = np.floor(xyz / c.grid_cell_m).astype(np.int64)
            _, first, inverse = np.unique(cells, axis=0, return_index=True, return_inverse=True)
            self._seen = np.bincount(inverse.reshape(-1), weights=seen).astype(np.int64)  # scans per cell
            self._xyz, self._stamp = xyz[first], stamp[first]  # the newest return of each cell
        return earlier


__all__ = ["ObstacleMemory"]
