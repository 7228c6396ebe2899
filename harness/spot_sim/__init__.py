"""A simulated Spot that the unmodified Spot SDK client drives over gRPC.

``SpotSimServer(SpotSimConfig(...)).start()`` serves auth, directory, robot-id, time-sync, lease,
e-stop, power, robot-state and robot-command on one TLS port, with the PyBullet body of
:mod:`harness.sim_base` on flat ground, or a robot in a world (:mod:`harness.sim_world`), stepped in
real time behind it. See README.md in this folder.
"""

from harness.spot_sim.body import SimulatedBody, WorldBody, flat_ground_body, halt_body, world_body
from harness.spot_sim.certs import CertificateSet, generate_certificates
from harness.spot_sim.errors import RemoteBindRefusedError, SpotSimConfigError, SpotSimStartError
from harness.spot_sim.link import TcpLink
from harness.spot_sim.robot import SimSpotParams, SimulatedSpot, TraceSample
from harness.spot_sim.server import SpotSimConfig, SpotSimServer, is_loopback

__all__ = [
    "CertificateSet",
    "RemoteBindRefusedError",
    "SimSpotParams",
    "SimulatedBody",
    "SimulatedSpot",
    "SpotSimConfig",
    "SpotSimConfigError",
    "SpotSimServer",
    "SpotSimStartError",
    "TcpLink",
    "TraceSample",
    "WorldBody",
    "flat_ground_body",
    "generate_certificates",
    "halt_body",
    "is_loopback",
    "world_body",
]
