"""TLS material of the simulated Spot: a private CA and a ``*.spot.robot`` server certificate.

The Spot SDK opens one TLS channel per service authority (``auth.spot.robot``, ``api.spot.robot``,
``id.spot.robot`` and the authorities the directory lists) and checks the server certificate against
the CA it was given (``create_standard_sdk(..., cert_resource_glob=CA)``). One server certificate
whose subject alternative names are ``*.spot.robot`` (plus ``localhost`` and the loopback
addresses), signed by a CA made at start, therefore serves every service on one port.

Keys are ECDSA P-256 (fast to generate); they live only as long as the simulator's run.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

SERVER_NAMES = ("*.spot.robot", "spot.robot", "localhost")
SERVER_ADDRESSES = ("127.0.0.1", "::1")


@dataclass(frozen=True)
class CertificateSet:
    """PEM files written for one simulator run.

    Attributes:
        ca_cert: The CA certificate a client trusts (``DIR/ca.pem``).
        server_cert: The server certificate chain (``DIR/server.pem``).
        server_key: The server's private key (``DIR/server-key.pem``, mode 0600).
    """

    ca_cert: Path
    server_cert: Path
    server_key: Path

    def server_credentials_pem(self) -> tuple[bytes, bytes]:
        """``(private key PEM, certificate chain PEM)`` for ``grpc.ssl_server_credentials``."""
        return self.server_key.read_bytes(), self.server_cert.read_bytes()


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "GrASPE simulated Spot"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, mode)


def generate_certificates(cert_dir: str | os.PathLike[str], valid_days: int = 30) -> CertificateSet:
    """Make a CA and a server certificate for ``*.spot.robot`` and write them to ``cert_dir``.

    Args:
        cert_dir: Folder to write ``ca.pem``, ``server.pem`` and ``server-key.pem`` to (created).
        valid_days: Validity of both certificates [days].

    Returns:
        The paths written.
    """
    directory = Path(cert_dir)
    directory.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC)
    not_before, not_after = now - dt.timedelta(minutes=5), now + dt.timedelta(days=valid_days)

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name("GrASPE simulated Spot CA")
    ca_cert = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )

    server_key = ec.generate_private_key(ec.SECP256R1())
    alt_names: list[x509.GeneralName] = [x509.DNSName(n) for n in SERVER_NAMES]
    alt_names += [x509.IPAddress(ipaddress.ip_address(a)) for a in SERVER_ADDRESSES]
    server_cert = (
        x509.CertificateBuilder()
        .subject_name(_name("*.spot.robot"))
        .issuer_name(ca_name)
        .public_key(server_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )

    paths = CertificateSet(directory / "ca.pem", directory / "server.pem", directory / "server-key.pem")
    _write(paths.ca_cert, ca_cert.public_bytes(serialization.Encoding.PEM), 0o644)
    _write(paths.server_cert, server_cert.public_bytes(serialization.Encoding.PEM), 0o644)
    _write(paths.server_key, _pem_key(server_key), 0o600)
    return paths
