"""Leg kinematics of a quadruped read from its URDF through pinocchio.

The model is built as a FIXED-base model (no free-flyer), so every position here is in the base
link frame ``B``. Joint vectors ``q12`` are always in the registry's order: legs FL, FR, HL, HR, each
(abduction, hip flexion, knee). Pinocchio orders its configuration vector by the kinematic tree, so the
mapping between the two is built explicitly from the joint names (:attr:`LegKinematics.q_index`).

Inverse kinematics is damped least squares (Levenberg-Marquardt with a fixed damping ``mu``) on the
foot positions, all four legs at once:

    dq_i = J_i^T (J_i J_i^T + mu^2 I)^-1 (p_i^* - p_i(q_i)),   q_i <- clip(q_i + dq_i, q_lower, q_upper)

where ``J_i`` is leg i's 3x3 block of the foot's position Jacobian. Each iteration is one
``computeJointJacobians`` (which also runs the forward kinematics), four ``updateFramePlacement`` and
four ``getFrameJacobian`` calls, then batched numpy on (4, 3, 3) arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from harness.errors import IKError, UrdfLoadError

if TYPE_CHECKING:
    from harness.robots.registry import RobotSpec

__all__ = ["LEG_LABELS", "LegKinematics"]

LEG_LABELS: tuple[str, str, str, str] = ("FL", "FR", "HL", "HR")
"""Leg order of every (4, ...) array: front left, front right, hind left, hind right."""

_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _read_only(array: ArrayLike) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def _lowest_point_z(geometry: Any, placement: pin.SE3) -> float | None:
    """Lowest z (in the placement's reference frame) of a coal collision geometry, None if unknown."""
    rotation = np.asarray(placement.rotation)
    centre_z = float(placement.translation[2])
    kind = type(geometry).__name__
    if kind == "Sphere":
        return centre_z - float(geometry.radius)
    if kind in ("Cylinder", "Capsule"):
        axis_z = abs(float(rotation[2, 2]))
        radius = float(geometry.radius)
        half = float(geometry.halfLength)
        if kind == "Capsule":
            return centre_z - half * axis_z - radius
        return centre_z - half * axis_z - radius * math.sqrt(max(0.0, 1.0 - axis_z**2))
    if kind == "Box":
        half_sides = np.asarray(geometry.halfSide, dtype=float)
        return centre_z - float(np.abs(rotation[2]) @ half_sides)
    for accessor in ("vertices", "points"):
        getter = getattr(geometry, accessor, None)
        if callable(getter):
            try:
                vertices = np.asarray(getter(), dtype=float).reshape(-1, 3)
            except (TypeError, ValueError, RuntimeError):
                continue
            if vertices.size:
                return centre_z + float(np.min(vertices @ rotation[2]))
    return None


class LegKinematics:
    """Foot positions, Jacobians and leg IK of a quadruped, in the base link frame.

    Args:
        urdf_path: URDF file (mesh paths resolvable: absolute or through ``package_dirs``).
        leg_joints: The 12 leg joint names, FL, FR, HL, HR x (abduction, hip, knee).
        foot_frames: The 4 foot frame (link) names, FL, FR, HL, HR.
        stand_q: Standing joint angles (12,) [rad], same order as ``leg_joints``.
        package_dirs: Directories for ``package://`` mesh URIs of the collision geometry.
        damping: Damping ``mu`` of the least-squares step [m].
        max_step_rad: Largest change of one joint in one IK iteration [rad].

    Raises:
        UrdfLoadError: if pinocchio cannot read the file or a named joint or frame is missing.
    """

    def __init__(
        self,
        urdf_path: Path | str,
        leg_joints: Sequence[str],
        foot_frames: Sequence[str],
        stand_q: Sequence[float],
        package_dirs: Sequence[Path | str] = (),
        damping: float = 1e-2,
        max_step_rad: float = 0.5,
    ) -> None:
        path = Path(urdf_path)
        if len(leg_joints) != 12 or len(foot_frames) != 4 or len(stand_q) != 12:
            raise ValueError(
                f"Expected 12 leg joints, 4 foot frames and 12 standing angles "
                f"(got {len(leg_joints)}, {len(foot_frames)}, {len(stand_q)})"
            )
        if not path.is_file():
            raise UrdfLoadError(str(path), "file not found")
        try:
            model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise UrdfLoadError(str(path), f"pinocchio: {exc}") from exc
        self.urdf_path = path
        self.model = model
        self.data = model.createData()
        self.leg_joints = tuple(leg_joints)
        self.foot_frames = tuple(foot_frames)
        self.damping = float(damping)
        self.max_step_rad = float(max_step_rad)

        joint_ids = []
        for name in self.leg_joints:
            if not model.existJointName(name):
                raise UrdfLoadError(str(path), f"no joint named {name!r}")
            jid = model.getJointId(name)
            if model.nqs[jid] != 1 or model.nvs[jid] != 1:
                raise UrdfLoadError(str(path), f"joint {name!r} is not a one-dof revolute/prismatic joint")
            joint_ids.append(jid)
        self._joint_ids = tuple(int(j) for j in joint_ids)
        # Pinocchio configuration index of each of the 12 spec joints (pinocchio orders by the tree).
        self.q_index = np.array([model.idx_qs[j] for j in joint_ids], dtype=int)
        self.q_index.setflags(write=False)
        v_cols = np.array([model.idx_vs[j] for j in joint_ids]).reshape(4, 3)
        # a leg's columns as a slice where they are consecutive (a slice is half the cost of a gather)
        self._v_cols = tuple(
            slice(int(c[0]), int(c[0]) + 3) if np.array_equal(c, c[0] + np.arange(3)) else c for c in v_cols
        )

        frame_ids = []
        for leg, name in enumerate(self.foot_frames):
            if not model.existFrame(name):
                raise UrdfLoadError(str(path), f"no frame named {name!r}")
            fid = model.getFrameId(name)
            support = set(model.supports[model.frames[fid].parentJoint])
            missing = [
                self.leg_joints[3 * leg + k] for k in range(3) if joint_ids[3 * leg + k] not in support
            ]
            if missing:
                raise UrdfLoadError(str(path), f"joints {missing} do not move foot frame {name!r}")
            frame_ids.append(fid)
        self._frame_ids = tuple(frame_ids)

        self._q_full = pin.neutral(model)
        self.q_lower = _read_only(model.lowerPositionLimit[self.q_index])
        self.q_upper = _read_only(model.upperPositionLimit[self.q_index])
        self._lower43 = self.q_lower.reshape(4, 3)
        self._upper43 = self.q_upper.reshape(4, 3)
        self._mu2_eye = (self.damping**2) * np.eye(3)
        stand = np.asarray(stand_q, dtype=float)
        if np.any(stand < self.q_lower - 1e-9) or np.any(stand > self.q_upper + 1e-9):
            raise ValueError(f"Expected standing angles within the joint limits (got {stand.tolist()})")
        self.stand_q = _read_only(stand)

        pin.forwardKinematics(model, self.data, self._full(stand))
        self.hip_positions = _read_only([self.data.oMi[j].translation for j in self._joint_ids[::3]])
        self.nominal_foot_positions = _read_only(self.foot_positions(stand))
        lowest = self._lowest_foot_points(path, package_dirs, stand)
        self.foot_radius_m = float(np.mean(self.nominal_foot_positions[:, 2] - lowest))
        self.standing_height_m = float(-np.min(lowest))
        self.leg_reach_m = self._leg_reach()
        # computeTotalMass skips joint 0, which in a fixed-base model carries the base link's mass.
        self.total_mass_kg = float(sum(inertia.mass for inertia in model.inertias))

    @classmethod
    def from_spec(cls, spec: RobotSpec, **kwargs: float) -> LegKinematics:
        """Kinematics of a registry robot (the same URDF file PyBullet loads).

        Args:
            spec: The robot.
            **kwargs: ``damping`` and ``max_step_rad`` of the IK.
        """
        return cls(
            spec.urdf_path, spec.leg_joints, spec.foot_frames, spec.stand_q, spec.package_dirs, **kwargs
        )

    # -- model queries --------------------------------------------------------------------------------
    def _full(self, q12: np.ndarray) -> np.ndarray:
        q = self._q_full.copy()
        q[self.q_index] = q12
        return q

    def _feet(self) -> np.ndarray:
        """Foot positions (4, 3) after the joint placements of ``self.data`` were updated."""
        model, data = self.model, self.data
        return np.array([pin.updateFramePlacement(model, data, f).translation for f in self._frame_ids])

    def _jacobians(self) -> np.ndarray:
        """Per-leg 3x3 foot position Jacobians after ``computeJointJacobians``."""
        model, data = self.model, self.data
        return np.array(
            [
                pin.getFrameJacobian(model, data, f, _WORLD_ALIGNED)[:3, cols]
                for f, cols in zip(self._frame_ids, self._v_cols, strict=True)
            ]
        )

    def foot_positions(self, q12: np.ndarray) -> np.ndarray:
        """Foot frame positions in the base frame.

        Args:
            q12: Joint angles (12,) [rad], spec order.

        Returns:
            (4, 3) positions [m], legs FL, FR, HL, HR.
        """
        pin.forwardKinematics(self.model, self.data, self._full(np.asarray(q12, dtype=float)))
        return self._feet()

    def foot_jacobians(self, q12: np.ndarray) -> np.ndarray:
        """Jacobians of the foot positions (base frame) w.r.t. each leg's own joints.

        Args:
            q12: Joint angles (12,) [rad], spec order.

        Returns:
            (4, 3, 3): ``J[i, r, c] = d p_i[r] / d q_i[c]``, ``q_i`` leg i's (abduction, hip, knee).
        """
        pin.computeJointJacobians(self.model, self.data, self._full(np.asarray(q12, dtype=float)))
        pin.updateFramePlacements(self.model, self.data)
        return self._jacobians()

    def inverse_kinematics(
        self,
        targets: np.ndarray,
        q_init: np.ndarray | None = None,
        max_iters: int = 8,
        tol: float = 1e-4,
        strict: bool = False,
    ) -> np.ndarray:
        """Joint angles that put the feet at ``targets`` (damped least squares, warm-started).

        Joint limits are respected by clipping after every step. The result is, per leg, the iterate
        with the smallest residual.

        Args:
            targets: (4, 3) foot frame positions in the base frame [m].
            q_init: (12,) start angles [rad]; the standing angles when None.
            max_iters: Largest number of Jacobian evaluations.
            tol: Residual [m] below which a leg counts as solved.
            strict: Raise instead of returning a best effort when a leg misses ``tol``.

        Returns:
            (12,) joint angles [rad], spec order.

        Raises:
            IKError: if ``strict`` and a leg's residual stays above ``tol`` (the worst leg is named).
        """
        target = np.asarray(targets, dtype=float)
        if target.shape != (4, 3):
            raise ValueError(f"Expected targets of shape (4, 3) (got {target.shape})")
        lower, upper = self._lower43, self._upper43
        start = self.stand_q if q_init is None else np.asarray(q_init, dtype=float)
        q = np.minimum(np.maximum(start.reshape(4, 3), lower), upper)
        model, data, frame_ids, q_index = self.model, self.data, self._frame_ids, self.q_index
        full = self._q_full.copy()
        tol2 = tol * tol
        best_q = q
        best_err2 = np.full(4, np.inf)
        update = pin.updateFramePlacement
        for iteration in range(max_iters + 1):
            full[q_index] = q.ravel()
            pin.computeJointJacobians(model, data, full)  # also the forward kinematics
            feet = np.array([update(model, data, f).translation for f in frame_ids])
            error = target - feet
            err2 = (error * error).sum(axis=1)
            better = err2 < best_err2
            if better.all():  # the first iterate, and most of those that follow
                best_err2, best_q = err2, q
            else:
                best_err2 = np.where(better, err2, best_err2)
                best_q = np.where(better[:, None], q, best_q)
            if iteration == max_iters or best_err2.max() < tol2:
                break
            jac = self._jacobians()
            jac_t = jac.transpose(0, 2, 1)
            y = np.linalg.solve(jac @ jac_t + self._mu2_eye, error[:, :, None])
            step = np.minimum(np.maximum((jac_t @ y)[:, :, 0], -self.max_step_rad), self.max_step_rad)
            q = np.minimum(np.maximum(q + step, lower), upper)
        if strict and best_err2.max() >= tol2:
            worst = int(np.argmax(best_err2))
            raise IKError(LEG_LABELS[worst], float(np.sqrt(best_err2[worst])))
        return best_q.ravel()

    # -- construction helpers -------------------------------------------------------------------------
    def _lowest_foot_points(
        self, path: Path, package_dirs: Sequence[Path | str], q12: np.ndarray
    ) -> np.ndarray:
        """z of the lowest point of each foot's collision geometry at ``q12`` (foot frame z if none)."""
        feet_z = self.foot_positions(q12)[:, 2]
        try:
            geom = pin.buildGeomFromUrdf(
                self.model, str(path), pin.GeometryType.COLLISION, package_dirs=[str(d) for d in package_dirs]
            )
        except (RuntimeError, ValueError) as exc:
            raise UrdfLoadError(str(path), f"pinocchio collision geometry: {exc}") from exc
        lowest = feet_z.copy()
        for leg, fid in enumerate(self._frame_ids):
            points = []
            for obj in geom.geometryObjects:
                if obj.parentFrame != fid:
                    continue
                placement = self.data.oMi[obj.parentJoint] * obj.placement
                z = _lowest_point_z(obj.geometry, placement)
                if z is not None:
                    points.append(z)
            if points:
                lowest[leg] = min(points)
        return lowest

    def _leg_reach(self, coarse: int = 21, fine: int = 7, passes: int = 3) -> float:
        """Largest hip-to-foot distance over hip-flexion and knee angles within limits [m].

        A coarse grid over both joints' ranges (clipped to one turn), then ``passes`` finer grids
        around each leg's best point. The abduction angle does not change the distance: the hip point
        lies on the abduction axis.
        """
        lo = np.maximum(np.stack([self.q_lower[1::3], self.q_lower[2::3]], axis=1), -math.pi)  # (4, 2)
        span = np.minimum(np.stack([self.q_upper[1::3], self.q_upper[2::3]], axis=1), math.pi) - lo
        q = np.array(self.stand_q).reshape(4, 3)

        def distances(u: np.ndarray) -> np.ndarray:
            """Hip-to-foot distance (4,) at normalised angles u (4, 2) in [0, 1]."""
            q[:, 1:] = lo + u * span
            return np.linalg.norm(self.foot_positions(q.ravel()) - self.hip_positions, axis=1)

        centre = np.full((4, 2), 0.5)
        half = 0.5
        best_u = centre.copy()
        best = np.full(4, -np.inf)
        for n in [coarse] + [fine] * passes:
            offsets = np.linspace(-half, half, n)
            for du in offsets:
                for dv in offsets:
                    u = np.clip(centre + np.array([du, dv]), 0.0, 1.0)
                    d = distances(u)
                    better = d > best
                    best = np.where(better, d, best)
                    best_u[better] = u[better]
            centre = best_u.copy()
            half = 2.0 * half / (n - 1)  # one grid step of this pass
        return float(np.max(best))

    def __repr__(self) -> str:
        return (
            f"LegKinematics(urdf={self.urdf_path.name!r}, standing_height_m={self.standing_height_m:.3f}, "
            f"leg_reach_m={self.leg_reach_m:.3f}, foot_radius_m={self.foot_radius_m:.3f})"
        )
