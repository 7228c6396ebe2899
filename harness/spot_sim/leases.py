"""The lease service's bookkeeping: who owns the robot's body, and whether a request's lease is current.

A lease is ``(resource, epoch, sequence)``: the robot issues ``sequence = [n]`` on acquire or take;
the SDK's lease wallet makes a sublease ``[n, 0]`` for its client and advances the last number with
each request (``[n, 1]``, ``[n, 2]``...). A request is accepted when its lease descends from the lease
the robot issued last (same epoch and resource, same root ``n``); a lease from an earlier root is
``STATUS_OLDER`` (another client took the robot since), one from a foreign epoch is
``STATUS_WRONG_EPOCH``, one whose root was returned is ``STATUS_REVOKED``.

Simplification: the robot does not enforce that the sub-sequence of one holder keeps increasing,
so two requests of the same client that overtake each other on the wire are both accepted.

An owner that neither retains the lease nor uses it for ``stale_s`` holds a *stale* lease: another
client may then acquire it without taking it (as on the robot, where a lost client's lease goes
stale).
"""

from __future__ import annotations

import secrets
import threading
from dataclasses import dataclass

from bosdyn.api import lease_pb2

from harness.spot_sim.robot_clock import to_timestamp

BODY = "body"
RESOURCES = (BODY,)


@dataclass
class _Holder:
    lease: lease_pb2.Lease
    owner: lease_pb2.LeaseOwner
    last_use_s: float


class LeaseManager:
    """Leases of the robot's resources (only ``body``: the simulated robot has no arm).

    Args:
        stale_s: Time without a retain or a use after which a lease is stale [s].
    """

    def __init__(self, stale_s: float = 5.0) -> None:
        self.stale_s = float(stale_s)
        self.epoch = f"graspe-sim-{secrets.token_hex(6)}"
        self._root: dict[str, int] = dict.fromkeys(RESOURCES, 0)
        self._holders: dict[str, _Holder | None] = dict.fromkeys(RESOURCES, None)
        self._lock = threading.Lock()

    # -- queries -------------------------------------------------------------------------------------
    def holder(self, resource: str = BODY) -> lease_pb2.LeaseOwner | None:
        """The owner of ``resource`` now, or ``None``."""
        with self._lock:
            h = self._holders.get(resource)
            return None if h is None else h.owner

    def is_stale(self, now_s: float, resource: str = BODY) -> bool:
        """Whether ``resource`` is held by an owner that has gone quiet for ``stale_s``."""
        with self._lock:
            h = self._holders.get(resource)
            return h is not None and now_s - h.last_use_s > self.stale_s

    # -- lease service -------------------------------------------------------------------------------
    def _issue(self, resource: str, owner: lease_pb2.LeaseOwner, now_s: float) -> lease_pb2.Lease:
        self._root[resource] += 1
        lease = lease_pb2.Lease(
            resource=resource, epoch=self.epoch, sequence=[self._root[resource]], client_names=["root"]
        )
        self._holders[resource] = _Holder(lease, owner, now_s)
        return lease

    def acquire(
        self,
        resource: str,
        owner: lease_pb2.LeaseOwner,
        now_s: float,
        response: lease_pb2.AcquireLeaseResponse,
    ) -> None:
        """Fill an ``AcquireLeaseResponse``: refused while a non-stale owner holds the resource."""
        status = lease_pb2.AcquireLeaseResponse
        with self._lock:
            if resource not in self._holders:
                response.status = status.STATUS_INVALID_RESOURCE
                return
            h = self._holders[resource]
            if h is not None and now_s - h.last_use_s <= self.stale_s:
                response.status = status.STATUS_RESOURCE_ALREADY_CLAIMED
                response.lease_owner.CopyFrom(h.owner)
                return
            response.lease.CopyFrom(self._issue(resource, owner, now_s))
            response.lease_owner.CopyFrom(owner)
            response.status = status.STATUS_OK

    def take(
        self, resource: str, owner: lease_pb2.LeaseOwner, now_s: float, response: lease_pb2.TakeLeaseResponse
    ) -> None:
        """Fill a ``TakeLeaseResponse``: the resource changes hands whoever held it."""
        status = lease_pb2.TakeLeaseResponse
        with self._lock:
            if resource not in self._holders:
                response.status = status.STATUS_INVALID_RESOURCE
                return
            response.lease.CopyFrom(self._issue(resource, owner, now_s))
            response.lease_owner.CopyFrom(owner)
            response.status = status.STATUS_OK

    def return_lease(self, lease: lease_pb2.Lease, response: lease_pb2.ReturnLeaseResponse) -> None:
        """Fill a ``ReturnLeaseResponse``: only the current holder's lease can be returned."""
        status = lease_pb2.ReturnLeaseResponse
        with self._lock:
            if lease.resource not in self._holders:
                response.status = status.STATUS_INVALID_RESOURCE
                return
            h = self._holders[lease.resource]
            if h is None or not self._descends(lease, h.lease):
                response.status = status.STATUS_NOT_ACTIVE_LEASE
            else:
                self._holders[lease.resource] = None
                response.status = status.STATUS_OK

    def use(self, lease: lease_pb2.Lease, now_s: float, result: lease_pb2.LeaseUseResult) -> bool:
        """Check a request's lease, fill ``result`` and count it as a use; returns whether it is OK."""
        use = lease_pb2.LeaseUseResult
        result.attempted_lease.CopyFrom(lease)
        with self._lock:
            if not lease.resource or not lease.sequence:
                result.status = use.STATUS_INVALID_LEASE
                return False
            if lease.resource not in self._holders:
                result.status = use.STATUS_UNMANAGED
                return False
            if lease.epoch != self.epoch:
                result.status = use.STATUS_WRONG_EPOCH
                return False
            h = self._holders[lease.resource]
            root = self._root[lease.resource]
            if h is not None:
                result.owner.CopyFrom(h.owner)
                result.latest_known_lease.CopyFrom(h.lease)
                result.previous_lease.CopyFrom(h.lease)
            if lease.sequence[0] > root:
                result.status = use.STATUS_INVALID_LEASE
                return False
            if h is None:
                result.status = use.STATUS_REVOKED if lease.sequence[0] == root else use.STATUS_OLDER
                return False
            if lease.sequence[0] < root:
                result.status = use.STATUS_OLDER
                return False
            h.last_use_s = now_s
            result.latest_known_lease.CopyFrom(lease)
            result.status = use.STATUS_OK
            return True

    def list_leases(self, now_s: float, response: lease_pb2.ListLeasesResponse) -> None:
        """Fill a ``ListLeasesResponse`` with every resource, its holder and staleness."""
        with self._lock:
            for resource, h in self._holders.items():
                entry = response.resources.add(resource=resource)
                if h is not None:
                    entry.lease.CopyFrom(h.lease)
                    entry.lease_owner.CopyFrom(h.owner)
                    entry.stale_time.CopyFrom(to_timestamp(h.last_use_s + self.stale_s))
                    entry.is_stale = now_s - h.last_use_s > self.stale_s

    @staticmethod
    def _descends(lease: lease_pb2.Lease, issued: lease_pb2.Lease) -> bool:
        return (
            lease.resource == issued.resource
            and lease.epoch == issued.epoch
            and len(lease.sequence) >= 1
            and lease.sequence[0] == issued.sequence[0]
        )
