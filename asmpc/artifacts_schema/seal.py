"""The seal: a fixed header in the HDF5 user block, checked with hashlib before HDF5 parses anything.

An artifact is an HDF5 file written with a 512-byte user block (``h5py.File(...,
userblock_size=512)``); libhdf5 finds its superblock at offset 512 and never reads the
block. The block holds this header (integers little-endian; docs/artifact_schema.md):

    offset  size  field
         0     8  magic  b"\\x89ASMPC\\r\\n"
         8     2  seal_version      1
        10     2  header_bytes      512 (= the HDF5 user block size)
        12     2  digest_algorithm  1 = SHA-256
        14     2  signature_algorithm  0 = unsigned, 1 = Ed25519
        16     8  payload_bytes     bytes after the header (file size - 512)
        24    32  payload_sha256    SHA-256 of every byte after the header
        56    32  key_id            SHA-256 of the signer's raw 32-byte public key (zeros: unsigned)
        88    64  signature         Ed25519 over bytes [0, 88) (zeros: unsigned)
       152    32  header_sha256     SHA-256 of bytes [0, 152)
       184   328  reserved          zeros

The header is independent of the HDF5 schema version (``/@schema_version``): it seals
whatever HDF5 payload follows it. Signing needs the optional ``cryptography`` package
(``pip install 'asmpc[sign]'``); it is imported only when a key is used, so the runtime
without trusted keys needs only the standard library.

Key pair for signing:  ``python -m asmpc.artifacts_schema.seal keygen PATH`` writes the
private key PATH (PEM, mode 0600) and the public key PATH.pub (PEM).
"""

from __future__ import annotations

import hashlib
import os
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

MAGIC = b"\x89ASMPC\r\n"
SEAL_VERSION = 1
HEADER_BYTES = 512            # the HDF5 user block: a power of two >= 512
DIGEST_SHA256 = 1
SIG_NONE, SIG_ED25519 = 0, 1
_FIXED = struct.Struct("<8sHHHHQ32s32s")   # magic .. key_id: bytes [0, 88)
_SIGNED_END = _FIXED.size                  # 88
_SIG_END = _SIGNED_END + 64                # 152
_HEADER_END = _SIG_END + 32                # 184
INSTALL_HINT = "signing needs the 'cryptography' package: pip install 'asmpc[sign]'"


class SealError(Exception):
    """A seal check failed: ``check`` names it (the reader wraps it in ArtifactError)."""

    def __init__(self, check: str, detail: str):
        self.check, self.detail = check, detail
        super().__init__(f"({check}) {detail}")


@dataclass(frozen=True)
class Seal:
    seal_version: int
    signature_algorithm: int
    payload_bytes: int
    payload_sha256: bytes
    key_id: bytes
    signature: bytes

    @property
    def signed(self) -> bool:
        return self.signature_algorithm != SIG_NONE


def _crypto():
    try:
        from cryptography.hazmat.primitives.asymmetric import ed25519
        from cryptography.hazmat.primitives import serialization
    except ImportError:
        raise SealError("signature", INSTALL_HINT) from None
    return ed25519, serialization


def _raw_public(pub) -> bytes:
    _, ser = _crypto()
    return pub.public_bytes(ser.Encoding.Raw, ser.PublicFormat.Raw)


def key_id(public_key) -> bytes:
    """SHA-256 of an Ed25519 public key's raw 32 bytes (what the header stores)."""
    return hashlib.sha256(_raw_public(public_key)).digest()


def _key_bytes(source) -> tuple[bytes, str]:
    if isinstance(source, (bytes, bytearray)):
        return bytes(source), "<bytes>"
    p = Path(source)
    try:
        if not p.is_file():
            raise SealError("key", f"{p}: no such key file")
        if p.stat().st_size > 64 * 1024:
            raise SealError("key", f"{p}: too large for a key file")
        return p.read_bytes(), str(p)
    except OSError as e:
        raise SealError("key", f"{p}: cannot read: {e.strerror or e}") from None


def load_private_key(source):
    """An Ed25519 private key from a PEM (PKCS#8) file or bytes, or 32 raw bytes."""
    ed, ser = _crypto()
    if isinstance(source, ed.Ed25519PrivateKey):
        return source
    data, name = _key_bytes(source)
    try:
        if len(data) == 32 and not data.startswith(b"-----"):
            return ed.Ed25519PrivateKey.from_private_bytes(data)
        key = ser.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as e:
        raise SealError("key", f"{name}: not an unencrypted Ed25519 private key (PEM or 32 raw bytes): {e}") from None
    if not isinstance(key, ed.Ed25519PrivateKey):
        raise SealError("key", f"{name}: a {type(key).__name__}, expected an Ed25519 private key")
    return key


def load_public_key(source):
    """An Ed25519 public key from a PEM file or bytes, 32 raw bytes, a key object, or a private key."""
    ed, ser = _crypto()
    if isinstance(source, ed.Ed25519PublicKey):
        return source
    if isinstance(source, ed.Ed25519PrivateKey):
        return source.public_key()
    data, name = _key_bytes(source)
    try:
        if len(data) == 32 and not data.startswith(b"-----"):
            return ed.Ed25519PublicKey.from_public_bytes(data)
        key = ser.load_pem_public_key(data)
    except (ValueError, TypeError) as e:
        raise SealError("key", f"{name}: not an Ed25519 public key (PEM or 32 raw bytes): {e}") from None
    if not isinstance(key, ed.Ed25519PublicKey):
        raise SealError("key", f"{name}: a {type(key).__name__}, expected an Ed25519 public key")
    return key


def generate_key_pair(path) -> tuple[Path, Path]:
    """Write a new Ed25519 private key to PATH (PEM, 0600) and its public key to PATH.pub."""
    ed, ser = _crypto()
    path = Path(path)
    pub_path = path.with_name(path.name + ".pub")
    for p in (path, pub_path):
        if p.exists():
            raise SealError("key", f"{p} exists; not overwriting a key")
    key = ed.Ed25519PrivateKey.generate()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(key.private_bytes(ser.Encoding.PEM, ser.PrivateFormat.PKCS8, ser.NoEncryption()))
    pub_path.write_bytes(key.public_key().public_bytes(ser.Encoding.PEM, ser.PublicFormat.SubjectPublicKeyInfo))
    return path, pub_path


def _payload_sha256(fh, start: int) -> tuple[bytes, int]:
    h = hashlib.sha256()
    fh.seek(start)
    n = 0
    for chunk in iter(lambda: fh.read(1 << 20), b""):
        h.update(chunk)
        n += len(chunk)
    return h.digest(), n


def pack_header(payload_sha256: bytes, payload_bytes: int, signing_key=None) -> bytes:
    """The 512-byte header for a payload; signed when ``signing_key`` (Ed25519 private) is given."""
    if signing_key is None:
        fixed = _FIXED.pack(MAGIC, SEAL_VERSION, HEADER_BYTES, DIGEST_SHA256, SIG_NONE, payload_bytes,
                            payload_sha256, bytes(32))
        sig = bytes(64)
    else:
        key = load_private_key(signing_key)
        fixed = _FIXED.pack(MAGIC, SEAL_VERSION, HEADER_BYTES, DIGEST_SHA256, SIG_ED25519, payload_bytes,
                            payload_sha256, key_id(key.public_key()))
        sig = key.sign(fixed)
    head = fixed + sig
    head += hashlib.sha256(head).digest()
    return head + bytes(HEADER_BYTES - len(head))


def seal_file(path, signing_key=None) -> None:
    """(Re)write the header of an HDF5 file written with a 512-byte user block.

    Anyone can re-seal a file (the digest has no secret); only the holder of the private
    key can sign it. The reader refuses unsigned files when it is given trusted keys.
    """
    with open(path, "r+b") as fh:
        digest, n = _payload_sha256(fh, HEADER_BYTES)
        fh.seek(0)
        fh.write(pack_header(digest, n, signing_key))
        fh.flush()
        os.fsync(fh.fileno())


def parse_header(raw) -> Seal:
    """Check the header's own structure (magic, versions, sizes, header digest); no payload hashing."""
    if len(raw) < HEADER_BYTES:
        raise SealError("seal", f"{len(raw)} bytes: shorter than the {HEADER_BYTES}-byte seal header")
    head = bytes(raw[:HEADER_BYTES])
    if head[:8] != MAGIC:
        what = "an HDF5 file without the asmpc seal (built by an older asmpc? rebuild it)" \
            if head[:8] == b"\x89HDF\r\n\x1a\n" else "not an asmpc artifact"
        raise SealError("seal", f"no seal header (magic {head[:8]!r}): {what}")
    magic, ver, hbytes, dalg, salg, nbytes, digest, kid = _FIXED.unpack_from(head)
    if hashlib.sha256(head[:_SIG_END]).digest() != head[_SIG_END:_HEADER_END]:
        raise SealError("seal", "the seal header does not match its own SHA-256 (corrupted header)")
    if ver != SEAL_VERSION:
        raise SealError("seal", f"seal_version {ver}; this runtime reads seal version {SEAL_VERSION} only")
    if hbytes != HEADER_BYTES:
        raise SealError("seal", f"header_bytes {hbytes}, expected {HEADER_BYTES}")
    if dalg != DIGEST_SHA256:
        raise SealError("seal", f"digest algorithm {dalg} unknown (1 = SHA-256)")
    if salg not in (SIG_NONE, SIG_ED25519):
        raise SealError("seal", f"signature algorithm {salg} unknown (0 = none, 1 = Ed25519)")
    if any(head[_HEADER_END:]):
        raise SealError("seal", "reserved header bytes are not zero")
    sig = head[_SIGNED_END:_SIG_END]
    if salg == SIG_NONE and (any(kid) or any(sig)):
        raise SealError("seal", "unsigned header carries a key id or signature")
    return Seal(ver, salg, nbytes, digest, kid, sig)


def verify_bytes(raw, trusted_keys=None) -> Seal:
    """Verify a whole artifact held in memory, in order: header, signature (only when
    ``trusted_keys`` are given), payload size, payload SHA-256. Raises :class:`SealError`."""
    s = parse_header(raw)
    if trusted_keys is not None:
        verify_signature(raw, s, trusted_keys)
    have = len(raw) - HEADER_BYTES
    if have != s.payload_bytes:
        raise SealError("file_digest", f"payload is {have} bytes, the seal says {s.payload_bytes} "
                                       f"({'truncated' if have < s.payload_bytes else 'bytes added'})")
    if hashlib.sha256(memoryview(raw)[HEADER_BYTES:]).digest() != s.payload_sha256:
        raise SealError("file_digest", "the file does not match the SHA-256 in its seal (corrupted or edited)")
    return s


def verify_signature(raw, s: Seal, trusted_keys) -> None:
    keys = [load_public_key(k) for k in trusted_keys]
    if not keys:
        raise SealError("untrusted_key", "an empty list of trusted keys trusts nothing")
    if not s.signed:
        raise SealError("unsigned", "the artifact is not signed and trusted keys were given")
    by_id = {key_id(k): k for k in keys}
    key = by_id.get(s.key_id)
    if key is None:
        raise SealError("untrusted_key", f"signed by key {s.key_id.hex()[:16]}…, which is not among the "
                                         f"{len(keys)} trusted key(s) ({', '.join(i.hex()[:16] for i in by_id)})")
    from cryptography.exceptions import InvalidSignature
    try:
        key.verify(s.signature, bytes(raw[:_SIGNED_END]))
    except InvalidSignature:
        raise SealError("signature", f"the signature by key {s.key_id.hex()[:16]}… does not verify "
                                     "(the header was edited after signing)") from None


def _main(argv) -> int:
    if len(argv) != 2 or argv[0] != "keygen":
        print("usage: python -m asmpc.artifacts_schema.seal keygen PATH   "
              "(writes PATH, the private key, and PATH.pub)", file=sys.stderr)
        return 2
    try:
        os.makedirs(os.path.dirname(os.path.abspath(argv[1])), exist_ok=True)
        priv, pub = generate_key_pair(argv[1])
        kid = key_id(load_public_key(pub)).hex()
    except SealError as e:
        print(f"error: {e.detail}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: cannot write the key pair {argv[1]}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"private key {priv} (keep it on the build host), public key {pub} (key id {kid[:16]}…)")
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
