"""HTTPS for the console's web pages (``--tls``): WebXR needs a secure context, and from
another machine on the network ``http://`` is not one.

A certificate given with ``--tls-cert`` / ``--tls-key`` is used as it is. Otherwise one is
made at first start and kept in the sessions folder (``tls/console.crt``, ``tls/console.key``,
the key readable by its owner only): a self-signed P-256 certificate for the names and
addresses the pages are served on, valid for a year, made again when it has expired or
when it does not name the host asked for. Its SHA-256 fingerprint is printed at start, so
that the operator can check, once, that the certificate the headset is asked to trust is
this one.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import ipaddress
import os
import ssl
import stat
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

VALID_DAYS = 365


class TlsError(ValueError):
    """A certificate or key that cannot be used."""


class KeyNotPrivate(TlsError):
    """A key file others than its owner can read."""


@dataclass(frozen=True)
class TlsFiles:
    cert: Path
    key: Path

    def fingerprint(self) -> str:
        """SHA-256 of the certificate (DER), as browsers show it: AA:BB:..."""
        cert = x509.load_pem_x509_certificate(self.cert.read_bytes())
        digest = hashlib.sha256(cert.public_bytes(serialization.Encoding.DER)).hexdigest()
        return ":".join(digest[i:i + 2] for i in range(0, len(digest), 2)).upper()

    def context(self) -> ssl.SSLContext:
        """A server context for these files (TLS 1.2 at least); TlsError if unusable, or
        if the key can be read by others than its owner."""
        check_private(self.key)
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        ctx.minimum_version = ssl.TLSVersion.TLSv1_2
        try:
            ctx.load_cert_chain(self.cert, self.key)
        except (OSError, ssl.SSLError) as exc:
            raise TlsError(f"cannot use the certificate {self.cert} with the key "
                           f"{self.key}: {exc}") from exc
        return ctx


def check_private(key: Path) -> None:
    """TlsError unless the key file is readable by its owner alone (mode 600 or 400): a
    key others can read is a key others have."""
    try:
        mode = os.stat(key).st_mode
    except OSError as exc:
        raise TlsError(f"cannot read the TLS key {key}: {exc.strerror}") from None
    if mode & 0o077:
        raise KeyNotPrivate(f"the TLS key {key} can be read by others (mode "
                       f"{stat.filemode(mode)}): make it private (chmod 600 {key})")


def _san(names: tuple[str, ...]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for name in names:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(name.strip("[]"))))
        except ValueError:
            out.append(x509.DNSName(name))
    return out


def _names_of(cert: x509.Certificate) -> set[str]:
    try:
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return set()
    return {str(v) for v in san.get_values_for_type(x509.DNSName)} | \
        {str(v) for v in san.get_values_for_type(x509.IPAddress)}


def self_signed_pem(names: tuple[str, ...], days: int = VALID_DAYS,
                    now: datetime.datetime | None = None) -> tuple[bytes, bytes]:
    """A new self-signed certificate for these names/addresses and its key (PKCS#8), as
    PEM, made in memory."""
    cert, key = _self_signed(names, days, now)
    return (cert.public_bytes(serialization.Encoding.PEM),
            key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                              serialization.NoEncryption()))


def _self_signed(names: tuple[str, ...], days: int,
                 now: datetime.datetime | None) -> tuple[x509.Certificate,
                                                          ec.EllipticCurvePrivateKey]:
    now = now or datetime.datetime.now(datetime.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "gesture console"),
                         x509.NameAttribute(NameOID.ORGANIZATION_NAME, "gesture console")])
    cert = (x509.CertificateBuilder()
            .subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=days))
            .add_extension(x509.SubjectAlternativeName(_san(names)), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]),
                           critical=False)
            .sign(key, hashes.SHA256()))
    return cert, key


def make_self_signed(folder: Path, names: tuple[str, ...],
                     now: datetime.datetime | None = None) -> TlsFiles:
    """A new self-signed certificate and key in ``folder`` for these names/addresses."""
    cert, key = _self_signed(names, VALID_DAYS, now)
    folder.mkdir(parents=True, exist_ok=True)
    files = TlsFiles(folder / "console.crt", folder / "console.key")
    key_bytes = key.private_bytes(serialization.Encoding.PEM,
                                  serialization.PrivateFormat.PKCS8,
                                  serialization.NoEncryption())
    # A new file, never followed through a link someone left at its name, then renamed
    # over the old one (rename replaces a link, never writes through it).
    fresh = folder / f".console.key.{os.getpid()}.new"
    with contextlib.suppress(FileNotFoundError):
        fresh.unlink()
    fd = os.open(fresh, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key_bytes)
    os.replace(fresh, files.key)
    files.cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return files


def certificate_for(sessions: Path, names: tuple[str, ...], cert: Path | None = None,
                    key: Path | None = None) -> tuple[TlsFiles, bool]:
    """The files to serve HTTPS with, and whether they were made just now. Given files are
    checked (TlsError if they do not load); else the sessions folder's own, made or made
    again when missing, expired, or not naming every one of ``names``."""
    if (cert is None) != (key is None):
        raise TlsError("--tls-cert and --tls-key go together")
    if cert is not None and key is not None:
        for path in (cert, key):
            if not path.is_file():
                raise TlsError(f"no such file: {path}")
        given = TlsFiles(cert, key)
        given.context()
        return given, False
    folder = sessions / "tls"
    files = TlsFiles(folder / "console.crt", folder / "console.key")
    if files.key.is_symlink():
        raise TlsError(f"{files.key} is a symbolic link: the console's own key is a plain "
                       "file it made (remove the link, or give --tls-cert and --tls-key)")
    if files.cert.is_file() and files.key.is_file():
        try:
            existing = x509.load_pem_x509_certificate(files.cert.read_bytes())
            fresh = existing.not_valid_after_utc > datetime.datetime.now(datetime.UTC) \
                + datetime.timedelta(days=1)
            if fresh and set(names) <= _names_of(existing):
                files.context()
                return files, False
        except KeyNotPrivate:
            raise  # said, not silently made again
        except ValueError:
            pass  # unreadable: made again below
    return make_self_signed(folder, names), True
