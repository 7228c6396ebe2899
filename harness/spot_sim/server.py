"""The simulated Spot: a gRPC server that the unmodified Spot SDK client drives.

:class:`SpotSimServer` puts together the TLS material (:mod:`.certs`), the robot side
(:class:`~harness.spot_sim.robot.SimulatedSpot` over a simulated body), the services
(:mod:`.services`) behind a token-checking interceptor, and
:class:`~harness.realtime.RealTimeRunner`, which steps the body in real time (the robot's own cycle
runs after each physics step, under the runner's lock, which the services share). All services
share one port; the SDK reaches each by its TLS authority, which the one ``*.spot.robot``
certificate covers.

The server listens on a loopback address unless ``allow_remote`` is set: the simulated robot obeys
anyone who can reach it and knows the password.
"""

from __future__ import annotations

import ipaddress
import logging
import math
import socket
from collections.abc import Callable
from concurrent import futures
from dataclasses import dataclass, field
from pathlib import Path

import grpc

from harness.realtime import RealTimeError, RealTimeRunner
from harness.sim_base import MODES, Mode
from harness.spot_sim.auth import AuthStore
from harness.spot_sim.body import SimulatedBody, flat_ground_body, limits_for
from harness.spot_sim.certs import CertificateSet, generate_certificates
from harness.spot_sim.errors import RemoteBindRefusedError, SpotSimConfigError, SpotSimStartError
from harness.spot_sim.estop import EstopSystem
from harness.spot_sim.leases import LeaseManager
from harness.spot_sim.robot import SimSpotParams, SimulatedSpot
from harness.spot_sim.robot_clock import RobotClock
from harness.spot_sim.rpc import TokenInterceptor
from harness.spot_sim.services import add_services
from harness.spot_sim.time_sync import TimeSyncState

_LOG = logging.getLogger("harness.spot_sim")

BodyFactory = Callable[[], tuple[SimulatedBody, Callable[[], None]]]


@dataclass(frozen=True)
class SpotSimConfig:
    """Settings of a simulated Spot server.

    Attributes:
        username: The robot account's user name.
        password: Its password.
        cert_dir: Folder for the generated CA (``ca.pem``) and server certificate.
        host: Address to listen on (loopback unless ``allow_remote``).
        port: TCP port (0: any free port).
        mode: Simulated body: ``ideal`` (twist imposed, fast) or ``legged`` (real gait).
        seed: Seed of the simulation.
        allow_remote: Allow a non-loopback ``host``.
        require_estop: Start with a required e-stop endpoint slot (the robot is stopped until a client
            registers an endpoint), as on a robot.
        clock_offset_s: Offset of the robot's clock from this machine's [s] (exercises time sync).
        lease_stale_s: Time without lease use after which another client may acquire it [s].
        max_workers: gRPC handler threads.
        robot: Timings and thresholds of the robot.
        serial_number: The robot's serial number.
        nickname: The robot's nickname.
    """

    username: str
    password: str = field(repr=False)
    cert_dir: str
    host: str = "127.0.0.1"
    port: int = 0
    mode: Mode = "ideal"
    seed: int = 0
    allow_remote: bool = False
    require_estop: bool = True
    clock_offset_s: float = 0.0
    lease_stale_s: float = 5.0
    max_workers: int = 8
    robot: SimSpotParams = field(default_factory=SimSpotParams)
    serial_number: str = "graspe-sim-0001"
    nickname: str = "graspe-sim"

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("username", "password", "cert_dir", "host"):
            if not isinstance(getattr(self, f), str) or not getattr(self, f):
                raise SpotSimConfigError(
                    name, f, getattr(self, f) if f != "password" else "***", "expected a non-empty string"
                )
        if not (isinstance(self.port, int) and 0 <= self.port <= 65535):
            raise SpotSimConfigError(name, "port", self.port, "expected an integer in [0, 65535]")
        if self.mode not in MODES:
            raise SpotSimConfigError(name, "mode", self.mode, f"expected one of {MODES}")
        if not (isinstance(self.max_workers, int) and self.max_workers >= 1):
            raise SpotSimConfigError(name, "max_workers", self.max_workers, "expected an integer >= 1")
        if not (math.isfinite(self.lease_stale_s) and self.lease_stale_s > 0):
            raise SpotSimConfigError(
                name, "lease_stale_s", self.lease_stale_s, "expected a finite number > 0"
            )
        if not math.isfinite(self.clock_offset_s):
            raise SpotSimConfigError(name, "clock_offset_s", self.clock_offset_s, "expected a finite number")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or a name) refers to this machine's loopback interface only."""
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    addresses = {str(info[4][0]) for info in infos}
    return bool(addresses) and all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses)


class RobotCycle:
    """What the real-time runner steps: one physics step of the body, then the robot's own cycle.

    Args:
        body: The simulated body.
        clock: The robot's clock (the cycle's time stamps).
    """

    def __init__(self, body: SimulatedBody, clock: RobotClock) -> None:
        self.body = body
        self.clock = clock
        self.spot: SimulatedSpot | None = None

    def step(self) -> None:
        """Step the body; then e-stop timeouts, power and posture transitions, the trace."""
        self.body.step()
        if self.spot is not None:
            self.spot.tick(self.clock.now())

    def now(self) -> float:
        """Simulated time [s]."""
        return self.body.now()


class SpotSimServer:
    """A simulated Spot on a gRPC port.

    Args:
        config: Server settings.
        body_factory: Makes the simulated body and its closer (default: a Spot-like
            :class:`~harness.sim_base.SimBase` on flat ground in ``config.mode``).

    Raises:
        RemoteBindRefusedError: If ``config.host`` is not a loopback address and ``allow_remote`` is
            not set (checked before anything starts).
    """

    def __init__(self, config: SpotSimConfig, body_factory: BodyFactory | None = None) -> None:
        if not config.allow_remote and not is_loopback(config.host):
            raise RemoteBindRefusedError(config.host)
        self.config = config
        self._body_factory = body_factory or (lambda: flat_ground_body(config.mode, config.seed))
        self.certificates: CertificateSet | None = None
        self.spot: SimulatedSpot | None = None
        self.runner: RealTimeRunner | None = None
        self.port = 0
        self._server: grpc.Server | None = None
        self._close_body: Callable[[], None] | None = None

    @property
    def address(self) -> str:
        """``host:port`` the server listens on."""
        host = self.config.host
        return f"[{host}]:{self.port}" if ":" in host else f"{host}:{self.port}"

    @property
    def ca_cert(self) -> Path:
        """The CA certificate a client must trust."""
        if self.certificates is None:
            raise SpotSimStartError(self.address, "the server has not been started")
        return self.certificates.ca_cert

    def start(self) -> SpotSimServer:
        """Generate the certificates, build the body, open the port, start stepping."""
        cfg = self.config
        try:
            self.certificates = generate_certificates(cfg.cert_dir)
        except OSError as exc:
            raise SpotSimConfigError(
                type(cfg).__name__, "cert_dir", cfg.cert_dir, f"cannot write: {exc}"
            ) from exc
        body, self._close_body = self._body_factory()
        clock = RobotClock(cfg.clock_offset_s)
        auth = AuthStore(cfg.username, cfg.password)
        cycle = RobotCycle(body, clock)
        runner = RealTimeRunner(cycle)
        self.spot = cycle.spot = SimulatedSpot(
            body,
            limits_for(cfg.mode),
            cfg.robot,
            clock,
            EstopSystem(cfg.require_estop),
            LeaseManager(cfg.lease_stale_s),
            TimeSyncState(),
            lock=runner.lock,
        )
        server = grpc.server(
            futures.ThreadPoolExecutor(max_workers=cfg.max_workers, thread_name_prefix="spot-sim-rpc"),
            interceptors=(TokenInterceptor(auth, clock),),
            options=(("grpc.so_reuseport", 0),),
        )
        add_services(server, clock, auth, self.spot, cfg.serial_number, cfg.nickname)
        credentials = grpc.ssl_server_credentials([self.certificates.server_credentials_pem()])
        bind = f"[{cfg.host}]:{cfg.port}" if ":" in cfg.host else f"{cfg.host}:{cfg.port}"
        try:
            self.port = server.add_secure_port(bind, credentials)
        except RuntimeError as exc:
            self.port = 0
            reason = str(exc)
        else:
            reason = "the port is in use or the address is not local"
        if not self.port:
            self._close()
            raise SpotSimStartError(bind, reason)
        server.start()
        self._server = server
        self.runner = runner.start()
        _LOG.info("simulated Spot listening on %s (mode %s)", self.address, cfg.mode)
        return self

    def stop(self, grace_s: float = 0.5) -> None:
        """Stop stepping, close the port (``grace_s`` for calls in flight), release the body."""
        if self.runner is not None:
            try:
                self.runner.stop()
            except RealTimeError:
                _LOG.exception("simulated Spot: the simulation had failed")
            self.runner = None
        if self._server is not None:
            self._server.stop(grace_s).wait()
            self._server = None
        self._close()

    def _close(self) -> None:
        if self._close_body is not None:
            self._close_body()
            self._close_body = None

    def __enter__(self) -> SpotSimServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
