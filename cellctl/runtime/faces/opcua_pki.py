"""The OPC UA server's certificate and trust list, in the pki folder (DESIGN §12).

`pki/own/cert.der` and `pki/own/private/key.pem` are created at first start (asyncua's own
helper: a self-signed application certificate with the server's application URI and the host
name; the key 0600); a certificate that no longer fits (expired, another URI) is made again.
`pki/trusted/` holds the client certificates (DER or PEM) the plant trusts: when it holds any,
only those clients may open a secure channel; when empty, any client certificate is accepted
and the user name and password decide (logged at start).
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

from cryptography.x509.oid import ExtendedKeyUsageOID

from cellctl import logs

_log = logs.get_logger("cellctl.runtime.opcua")


async def ensure_certificate(pki: Path, app_uri: str, cell_name: str) -> tuple[Path, Path]:
    from asyncua.crypto.cert_gen import setup_self_signed_certificate

    own = pki / "own"
    (own / "private").mkdir(parents=True, exist_ok=True)
    (pki / "trusted").mkdir(parents=True, exist_ok=True)
    os.chmod(own / "private", 0o700)
    cert, key = own / "cert.der", own / "private" / "key.pem"
    fresh = not cert.exists()
    await setup_self_signed_certificate(
        key, cert, app_uri, socket.gethostname(),
        [ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH],
        {"countryName": "CH", "organizationName": "cellctl", "localityName": cell_name})
    os.chmod(key, 0o600)
    if fresh:
        _log.info("opcua server certificate created", cert=str(cert), job=None, level=None,
                  task=None, agent=None)
    return cert, key


async def trust_validator(pki: Path) -> Any:
    """A validator of client certificates against `pki/trusted/` (None when it is empty)."""
    trusted = pki / "trusted"
    if not any(p.is_file() for p in trusted.glob("*")):
        _log.warning("opcua: no trusted client certificates in pki/trusted: any client "
                     "certificate is accepted (users still log in)", pki=str(pki), job=None,
                     level=None, task=None, agent=None)
        return None
    from asyncua.crypto.truststore import TrustStore
    from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

    store = TrustStore([trusted], [])
    await store.load()
    return CertificateValidator(CertificateValidatorOptions.TIME_RANGE
                                | CertificateValidatorOptions.TRUSTED
                                | CertificateValidatorOptions.PEER_CLIENT, store)
