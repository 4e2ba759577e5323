"""Ed25519 signatures on maps and updates: the service signs, vehicles verify.

Envelope (JSON, the only thing the service puts on ``.../map`` and ``.../updates``)::

    {"schema": "traction.friction.signed", "version": 1,
     "key_id": "<16 hex: first 8 bytes of SHA-256 of the raw public key>",
     "body": "<the map or update body, a JSON text>",
     "sig": "<base64 Ed25519 signature of the UTF-8 bytes of body>"}

The signature covers the body text exactly as sent, so no canonicalisation is needed
on the vehicle. A vehicle trusts a set of public keys (PEM files); an envelope whose
``key_id`` is not trusted, whose signature does not verify, or that is not an
envelope at all is refused with :class:`SignatureError`.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from pathlib import Path
from typing import Iterable

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from traction_control.cloud.errors import CloudConfigError, PayloadError, SignatureError
from traction_control.cloud.schema import (MAX_BODY_BYTES, SCHEMA_VERSION, check_fields,
                                           check_header, load_object)

ENVELOPE_SCHEMA = "traction.friction.signed"
_ENVELOPE_FIELDS = frozenset({"schema", "version", "key_id", "body", "sig"})


def key_id(public_key: Ed25519PublicKey) -> str:
    """Short identifier of a public key: 16 hex digits of SHA-256 of its raw bytes."""
    raw = public_key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


def load_private_key(path: str | Path) -> Ed25519PrivateKey:
    """Read an unencrypted PKCS#8 PEM Ed25519 private key.

    Raises:
        CloudConfigError: missing file or not an Ed25519 private key.
    """
    try:
        key = serialization.load_pem_private_key(Path(path).read_bytes(), password=None)
    except (OSError, ValueError, TypeError) as exc:
        raise CloudConfigError(f"signing key {path}: {exc}") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise CloudConfigError(f"signing key {path}: not an Ed25519 private key")
    return key


def load_public_key(path: str | Path) -> Ed25519PublicKey:
    """Read a PEM (SubjectPublicKeyInfo) Ed25519 public key.

    Raises:
        CloudConfigError: missing file or not an Ed25519 public key.
    """
    try:
        key = serialization.load_pem_public_key(Path(path).read_bytes())
    except (OSError, ValueError, TypeError) as exc:
        raise CloudConfigError(f"map public key {path}: {exc}") from None
    if not isinstance(key, Ed25519PublicKey):
        raise CloudConfigError(f"map public key {path}: not an Ed25519 public key")
    return key


def write_private(path: str | Path, data: bytes) -> None:
    """Write a secret (a private key, a password) to ``path`` with mode 0600, which it has
    before any byte is in it (a file that exists gets that mode first)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as stream:
        os.fchmod(stream.fileno(), 0o600)
        stream.write(data)


def write_key_pair(private_path: str | Path, public_path: str | Path) -> Ed25519PublicKey:
    """Make a new Ed25519 key pair; the private key file gets mode 0600."""
    key = Ed25519PrivateKey.generate()
    private_path, public_path = Path(private_path), Path(public_path)
    write_private(private_path, key.private_bytes(serialization.Encoding.PEM,
                                                  serialization.PrivateFormat.PKCS8,
                                                  serialization.NoEncryption()))
    public_path.write_bytes(key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo))
    return key.public_key()


class Signer:
    """Wraps bodies into signed envelopes.

    Args:
        private_key: the service's Ed25519 key.
    """

    def __init__(self, private_key: Ed25519PrivateKey) -> None:
        self._key = private_key
        self.key_id = key_id(private_key.public_key())

    def sign(self, body: bytes) -> bytes:
        """The envelope of ``body`` (UTF-8 JSON text) as bytes."""
        envelope = {"schema": ENVELOPE_SCHEMA, "version": SCHEMA_VERSION, "key_id": self.key_id,
                    "body": body.decode("utf-8"),
                    "sig": base64.b64encode(self._key.sign(body)).decode("ascii")}
        return json.dumps(envelope, separators=(",", ":")).encode()


class Verifier:
    """Opens envelopes signed by one of the trusted keys.

    Args:
        trusted: the public keys maps may be signed with (at least one).

    Raises:
        CloudConfigError: when ``trusted`` is empty.
    """

    def __init__(self, trusted: Iterable[Ed25519PublicKey]) -> None:
        self._keys = {key_id(k): k for k in trusted}
        if not self._keys:
            raise CloudConfigError("map verification needs at least one trusted public key")

    def open(self, envelope: bytes) -> bytes:
        """The verified body bytes of ``envelope``.

        Raises:
            SignatureError: not an envelope, unknown key, bad signature.
        """
        try:
            obj = load_object(envelope, max_bytes=MAX_BODY_BYTES + 4096, what="signed envelope")
            check_header(obj, ENVELOPE_SCHEMA, "signed envelope")
            check_fields(obj, _ENVELOPE_FIELDS, "signed envelope")
        except PayloadError as exc:
            raise SignatureError(f"unsigned or malformed envelope ({exc})") from None
        kid, body, sig = obj["key_id"], obj["body"], obj["sig"]
        if not all(isinstance(v, str) for v in (kid, body, sig)):
            raise SignatureError("signed envelope: key_id, body and sig must be strings")
        key = self._keys.get(kid)
        if key is None:
            raise SignatureError(f"signed envelope: key_id {kid[:32]!r} is not a trusted key")
        try:
            raw_sig = base64.b64decode(sig, validate=True)
            body_bytes: bytes = body.encode("utf-8")
            key.verify(raw_sig, body_bytes)
        except ValueError:  # binascii.Error, UnicodeEncodeError, non-ASCII base64 text
            raise SignatureError("signed envelope: sig is not base64 / body not UTF-8") from None
        except InvalidSignature:
            raise SignatureError(f"signed envelope: signature does not verify with key {kid}") \
                from None
        return body_bytes
