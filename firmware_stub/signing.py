"""MAVLink 2 signing: the key file, and pymavlink objects that sign and check frames.

Key file: one line of text, a passphrase (surrounding whitespace ignored); the 32-byte key
is SHA-256 of its UTF-8 bytes, as MAVProxy's `signing key PASSPHRASE` and QGroundControl's
signing key derive it, so all of them can share one passphrase. The file must be
accessible by its owner only (chmod 600), and the key lives in a `SigningKey` whose repr
shows the path, never the secret. The simulator reads keys through this module too, so the
key-file rules live in one place.

A signed parser refuses every unsigned or wrongly signed frame except RADIO_STATUS (as
ArduPilot's accept_unsigned_callback) and signs what it packs. pymavlink's own
check_signature records a stream's timestamp before it has checked the signature, so one
forged frame with a far-future timestamp would lock the real sender out; `_check_signature`
checks the signature first, as the C library does.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
import types
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_stub.config import ConfigError

FLAG = "--signing-key"
SIGNATURE_REFUSED = "Invalid signature"  # pymavlink's BAD_DATA reason for a refused frame
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z; timestamps count 10 us from here
NEW_STREAM_WINDOW = 6_000_000  # a new stream may start 60 s (in 10 us) behind our clock
_SIGNATURE_LEN = 13  # link id (1), timestamp (6), signature (6)


class SigningKey:
    """A MAVLink 2 signing secret and the file it came from; repr shows only the path."""

    __slots__ = ("path", "secret")

    def __init__(self, path: Path, secret: bytes) -> None:
        self.path = path
        self.secret = secret

    def __repr__(self) -> str:
        return f"SigningKey({str(self.path)!r})"


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy and QGroundControl derive from a passphrase."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(path: str | Path) -> SigningKey:
    """Read a key file; ConfigError (one line naming the file) when it is unfit."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            mode = os.fstat(file.fileno()).st_mode
            if not stat.S_ISREG(mode):
                raise ConfigError(path, FLAG, "not a regular file")
            if mode & 0o077:
                raise ConfigError(
                    path,
                    FLAG,
                    f"key file is open to group or others (mode {stat.S_IMODE(mode):04o}); "
                    f"run: chmod 600 {path}",
                )
            data = file.read()
    except FileNotFoundError:
        raise ConfigError(path, FLAG, "no such key file") from None
    except IsADirectoryError:
        raise ConfigError(path, FLAG, "not a regular file") from None
    except PermissionError:
        raise ConfigError(path, FLAG, "cannot read the key file (permission denied)") from None
    try:
        passphrase = data.decode("utf-8").split("\n", 1)[0].strip()
    except UnicodeDecodeError:
        raise ConfigError(path, FLAG, "expected one line of UTF-8 text (a passphrase)") from None
    if not passphrase:
        raise ConfigError(path, FLAG, "holds no passphrase (expected one line of text)")
    return SigningKey(path, key_from_passphrase(passphrase))


def signing_timestamp(now_s: float | None = None) -> int:
    """MAVLink signing time: 10 us units since 2015-01-01 (the wall clock's)."""
    now_s = time.time() if now_s is None else now_s
    return int(max(now_s - SIGNING_EPOCH_S, 0.0) * 1e5)


def accept_unsigned(mav: mavlink.MAVLink, msg_id: int) -> bool:
    """pymavlink's allow_unsigned_callback: only RADIO_STATUS may come unsigned."""
    return msg_id in UNSIGNED_ALLOWED


def new_signing(key: SigningKey, link_id: int = 0) -> mavlink.MAVLinkSigning:
    """Signing state for one link: sign outgoing frames, refuse unsigned incoming ones."""
    signing = mavlink.MAVLinkSigning()
    signing.secret_key = key.secret
    signing.sign_outgoing = True
    signing.allow_unsigned_callback = accept_unsigned
    signing.link_id = link_id
    signing.timestamp = signing_timestamp()
    return signing


def sign(mav: mavlink.MAVLink, signing: mavlink.MAVLinkSigning) -> mavlink.MAVLink:
    """Make a pymavlink MAVLink object use `signing` (shared by every parser of one link)."""
    mav.signing = signing
    mav.check_signature = types.MethodType(_check_signature, mav)
    return mav


def _check_signature(
    mav: mavlink.MAVLink, msgbuf: bytearray, src_system: int, src_component: int
) -> bool:
    """The signature first, then the timestamp: newer than the stream's last, or a new
    stream at most a minute behind our clock (replay protection)."""
    signing = mav.signing
    expected = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
        return False
    stream = (msgbuf[-_SIGNATURE_LEN], src_system, src_component)
    timestamp = int.from_bytes(msgbuf[-12:-6], "little")
    last = signing.stream_timestamps.get(stream)
    if last is None and timestamp + NEW_STREAM_WINDOW < signing.timestamp:
        return False
    if last is not None and timestamp <= last:
        return False
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def describe_refused(raw: bytes) -> str:
    """What a refused frame was, for logs: message, sender, unsigned or wrongly signed."""
    if len(raw) < 10 or raw[0] != mavlink.PROTOCOL_MARKER_V2:
        return f"a MAVLink 1 frame ({len(raw)} bytes): unsigned"
    msg_id = raw[7] | raw[8] << 8 | raw[9] << 16
    kind = mavlink.mavlink_map[msg_id].msgname if msg_id in mavlink.mavlink_map else msg_id
    how = "bad signature or replayed" if raw[2] & mavlink.MAVLINK_IFLAG_SIGNED else "unsigned"
    return f"{kind} from {raw[5]}/{raw[6]}: {how}"
