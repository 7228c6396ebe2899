"""The software e-stop system of the simulated Spot.

The robot holds an e-stop *configuration*: a list of endpoint slots (role, name, timeout). A client
registers an endpoint into a slot and must then check in more often than the endpoint's timeout,
answering the challenge of its previous check-in (``response = ~challenge`` on 64 bits). Each
check-in asserts a stop level: ``NONE`` (motion allowed), ``SETTLE_THEN_CUT`` (stop, sit, cut motor
power) or ``CUT`` (cut motor power at once). The robot's level is the most severe one among its
endpoints; an endpoint that was never checked in, or whose last valid check-in is older than its
timeout, counts as ``CUT``. Motor power cut by the e-stop stays off until the stop is released and
the motors are powered on again.

With ``require_endpoint`` (the default, as on a robot) the initial configuration holds one
unregistered ``PDB_rooted`` slot, so the robot is stopped until a client registers an endpoint and
allows motion; without it the configuration starts empty and nothing stops the robot.
"""

from __future__ import annotations

import secrets
import threading
from dataclasses import dataclass

from bosdyn.api import estop_pb2, robot_state_pb2

from harness.spot_sim.robot_clock import from_duration, to_duration, to_timestamp

CUT = estop_pb2.ESTOP_LEVEL_CUT
SETTLE_THEN_CUT = estop_pb2.ESTOP_LEVEL_SETTLE_THEN_CUT
NONE = estop_pb2.ESTOP_LEVEL_NONE
_MASK64 = (1 << 64) - 1
_SEVERITY = {CUT: 0, SETTLE_THEN_CUT: 1, NONE: 2}


@dataclass
class _Slot:
    endpoint: estop_pb2.EstopEndpoint
    registered: bool = False
    asserted: int = CUT
    last_valid_s: float | None = None
    challenge: int | None = None

    def level(self, now_s: float) -> tuple[int, str]:
        name = self.endpoint.name or self.endpoint.role
        if not self.registered or self.last_valid_s is None:
            return CUT, f"e-stop endpoint {name!r} has not checked in"
        if now_s - self.last_valid_s > from_duration(self.endpoint.timeout):
            return CUT, f"e-stop endpoint {name!r} timed out"
        if self.asserted != NONE:
            return (
                self.asserted,
                f"e-stop endpoint {name!r} asserts {estop_pb2.EstopStopLevel.Name(self.asserted)}",
            )
        return NONE, ""


class EstopSystem:
    """E-stop configuration, endpoints and the robot's resulting stop level.

    Args:
        require_endpoint: Start with one required (unregistered) endpoint slot.
    """

    REQUIRED_ROLE = "PDB_rooted"

    def __init__(self, require_endpoint: bool = True) -> None:
        self._lock = threading.Lock()
        self._config_counter = 0
        self._slots: list[_Slot] = []
        self.config_id = ""
        initial = estop_pb2.EstopConfig()
        if require_endpoint:
            initial.endpoints.add(role=self.REQUIRED_ROLE, name="required", timeout=to_duration(9.0))
        self._install(initial)

    def _install(self, config: estop_pb2.EstopConfig) -> None:
        self._config_counter += 1
        self.config_id = f"estop-config-{self._config_counter}"
        self._slots = []
        for ep in config.endpoints:
            endpoint = estop_pb2.EstopEndpoint()
            endpoint.CopyFrom(ep)
            endpoint.unique_id = secrets.token_hex(8)
            self._slots.append(_Slot(endpoint))

    def _config_proto(self) -> estop_pb2.EstopConfig:
        return estop_pb2.EstopConfig(unique_id=self.config_id, endpoints=[s.endpoint for s in self._slots])

    # -- the robot's level ------------------------------------------------------------------------
    def level(self, now_s: float) -> tuple[int, str]:
        """The robot's stop level now and why (empty when ``NONE``)."""
        with self._lock:
            worst, why = NONE, ""
            for slot in self._slots:
                lvl, reason = slot.level(now_s)
                if _SEVERITY[lvl] < _SEVERITY[worst]:
                    worst, why = lvl, reason
            return worst, why

    # -- the e-stop service -------------------------------------------------------------------------
    def get_config(self, response: estop_pb2.GetEstopConfigResponse) -> None:
        """Fill a ``GetEstopConfigResponse``."""
        with self._lock:
            response.active_config.CopyFrom(self._config_proto())

    def set_config(
        self,
        request: estop_pb2.SetEstopConfigRequest,
        response: estop_pb2.SetEstopConfigResponse,
        motors_on: bool,
    ) -> None:
        """Fill a ``SetEstopConfigResponse``; the configuration cannot change while motors are on."""
        status = estop_pb2.SetEstopConfigResponse
        with self._lock:
            if request.target_config_id != self.config_id:
                response.status = status.STATUS_INVALID_ID
            elif motors_on:
                response.status = status.STATUS_MOTORS_ON
            else:
                self._install(request.config)
                response.status = status.STATUS_SUCCESS
            response.active_config.CopyFrom(self._config_proto())

    def _find(self, target: estop_pb2.EstopEndpoint) -> _Slot | None:
        for slot in self._slots:
            if target.unique_id and slot.endpoint.unique_id != target.unique_id:
                continue
            if target.role and slot.endpoint.role != target.role:
                continue
            return slot
        return None

    def register(
        self,
        request: estop_pb2.RegisterEstopEndpointRequest,
        response: estop_pb2.RegisterEstopEndpointResponse,
    ) -> None:
        """Fill a ``RegisterEstopEndpointResponse``: the new endpoint replaces the target slot."""
        status = estop_pb2.RegisterEstopEndpointResponse
        new = request.new_endpoint
        with self._lock:
            slot = self._find(request.target_endpoint)
            if request.target_config_id != self.config_id:
                response.status = status.STATUS_CONFIG_MISMATCH
            elif slot is None:
                response.status = status.STATUS_ENDPOINT_MISMATCH
            elif from_duration(new.timeout) <= 0.0 or new.role != slot.endpoint.role:
                response.status = status.STATUS_INVALID_ENDPOINT
            else:
                slot.endpoint.CopyFrom(new)
                slot.endpoint.unique_id = secrets.token_hex(8)
                slot.registered, slot.asserted, slot.last_valid_s, slot.challenge = True, CUT, None, None
                response.new_endpoint.CopyFrom(slot.endpoint)
                response.status = status.STATUS_SUCCESS

    def deregister(
        self,
        request: estop_pb2.DeregisterEstopEndpointRequest,
        response: estop_pb2.DeregisterEstopEndpointResponse,
        motors_on: bool,
    ) -> None:
        """Fill a ``DeregisterEstopEndpointResponse``; not while motors are on."""
        status = estop_pb2.DeregisterEstopEndpointResponse
        with self._lock:
            slot = self._find(request.target_endpoint) if request.target_endpoint.unique_id else None
            if request.target_config_id != self.config_id:
                response.status = status.STATUS_CONFIG_MISMATCH
            elif slot is None or not slot.registered:
                response.status = status.STATUS_ENDPOINT_MISMATCH
            elif motors_on:
                response.status = status.STATUS_MOTORS_ON
            else:
                slot.registered, slot.last_valid_s, slot.challenge = False, None, None
                slot.endpoint.unique_id = secrets.token_hex(8)
                response.status = status.STATUS_SUCCESS

    def check_in(
        self, request: estop_pb2.EstopCheckInRequest, response: estop_pb2.EstopCheckInResponse, now_s: float
    ) -> None:
        """Fill an ``EstopCheckInResponse``: a correct answer to the last challenge sets the level."""
        status = estop_pb2.EstopCheckInResponse
        with self._lock:
            slot = next(
                (
                    s
                    for s in self._slots
                    if s.registered and s.endpoint.unique_id == request.endpoint.unique_id
                ),
                None,
            )
            if slot is None:
                response.status = status.STATUS_ENDPOINT_UNKNOWN
                return
            correct = slot.challenge is not None and request.response == (~slot.challenge & _MASK64)
            valid_level = request.stop_level in _SEVERITY
            slot.challenge = secrets.randbits(64)
            response.challenge = slot.challenge
            if not correct:
                response.status = status.STATUS_INCORRECT_CHALLENGE_RESPONSE
                return
            if valid_level:
                slot.asserted = request.stop_level
            slot.last_valid_s = now_s
            response.status = status.STATUS_OK

    def system_status(self, now_s: float, status: estop_pb2.EstopSystemStatus) -> None:
        """Fill an ``EstopSystemStatus``: each endpoint's level and the robot's."""
        level, why = self.level(now_s)
        with self._lock:
            for slot in self._slots:
                entry = status.endpoints.add()
                entry.endpoint.CopyFrom(slot.endpoint)
                entry.stop_level = slot.level(now_s)[0]
                if slot.last_valid_s is not None:
                    entry.time_since_valid_response.CopyFrom(to_duration(now_s - slot.last_valid_s))
        status.stop_level = level
        status.stop_level_details = why

    def robot_states(self, now_s: float) -> list[robot_state_pb2.EStopState]:
        """One software ``EStopState`` per endpoint slot, for the robot state."""
        st = robot_state_pb2.EStopState
        out = []
        with self._lock:
            for slot in self._slots:
                level, why = slot.level(now_s)
                out.append(
                    st(
                        timestamp=to_timestamp(now_s),
                        name=slot.endpoint.name or slot.endpoint.role,
                        type=st.TYPE_SOFTWARE,
                        state=st.STATE_NOT_ESTOPPED if level == NONE else st.STATE_ESTOPPED,
                        state_description=why,
                    )
                )
        return out
