"""mhmr_common.auth: key files, canonical bytes, HMAC, the verifier's replay gate."""
import dataclasses
import math
import stat

import pytest

from mhmr_common import auth
from mhmr_common.config import ConfigError
from mhmr_common.protocol import TaskOutcome

KEY = bytes(range(32))


def outcome(agent=2, performance=0.7, **changes) -> TaskOutcome:
    o = TaskOutcome(step=4, agent=agent, poi_id=7, attribute=1, complexity=2, difficulty=0.35,
                    performance=performance, success=performance >= 0.5, x=12.5, y=40.25)
    return dataclasses.replace(o, **changes)


# ----------------------------------------------------------------- key files
def test_new_key_file_is_random_private_and_replaces_an_old_one(tmp_path):
    path = auth.new_key_file(tmp_path / "outcome.key")
    first = path.read_bytes()
    assert len(first) == auth.KEY_BYTES
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert auth.read_key_file(path) == first
    auth.new_key_file(path)                     # a second run in the same run dir: a new key
    assert path.read_bytes() != first
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_new_key_file_never_writes_through_a_planted_symlink(tmp_path):
    target = tmp_path / "elsewhere"
    target.write_bytes(b"keep me")
    (tmp_path / "outcome.key").symlink_to(target)
    auth.new_key_file(tmp_path / "outcome.key")
    assert target.read_bytes() == b"keep me"
    assert not (tmp_path / "outcome.key").is_symlink()


def test_read_key_file_errors_name_the_parameter(tmp_path):
    with pytest.raises(ConfigError, match="outcome_key_file: cannot read .*missing"):
        auth.read_key_file(tmp_path / "missing")
    short = tmp_path / "short"
    short.write_bytes(b"abc")
    with pytest.raises(ConfigError, match="outcome_key_file: .*3 bytes"):
        auth.read_key_file(short)


# ----------------------------------------------------------------- canonical bytes and signatures
def test_canonical_bytes_cover_every_field_bit_exactly():
    base = auth.canonical_outcomes(0, 4, 5, [outcome()], ["uav_1"])
    assert base == auth.canonical_outcomes(0, 4, 5, [outcome()], ["uav_1"])
    changed = [auth.canonical_outcomes(1, 4, 5, [outcome()], ["uav_1"]),
               auth.canonical_outcomes(0, 5, 5, [outcome()], ["uav_1"]),
               auth.canonical_outcomes(0, 4, 6, [outcome()], ["uav_1"]),
               auth.canonical_outcomes(0, 4, 5, [outcome()], ["uav_2"]),
               auth.canonical_outcomes(0, 4, 5, [], []),
               auth.canonical_outcomes(0, 4, 5, [outcome(), outcome()], ["uav_1", "uav_1"])]
    for field in dataclasses.fields(TaskOutcome):
        value = getattr(outcome(), field.name)
        other = (not value) if isinstance(value, bool) else value + (1 if isinstance(value, int) else 1e-12)
        changed.append(auth.canonical_outcomes(0, 4, 5, [outcome(**{field.name: other})], ["uav_1"]))
    # the smallest float step still changes the bytes
    changed.append(auth.canonical_outcomes(0, 4, 5, [outcome(performance=math.nextafter(0.7, 1.0))], ["uav_1"]))
    assert base not in changed and len(set(changed)) == len(changed)


def test_sign_and_verify():
    sig = auth.sign(KEY, 0, 4, 5, [outcome()], ["uav_1"])
    assert len(sig) == auth.SIGNATURE_BYTES
    assert auth.verify(KEY, sig, 0, 4, 5, [outcome()], ["uav_1"])
    assert not auth.verify(KEY, sig, 0, 4, 5, [outcome(performance=1.0)], ["uav_1"])
    assert not auth.verify(b"another key of sixteen+ bytes", sig, 0, 4, 5, [outcome()], ["uav_1"])
    assert not auth.verify(KEY, sig[:-1] + bytes([sig[-1] ^ 1]), 0, 4, 5, [outcome()], ["uav_1"])
    assert not auth.verify(KEY, b"", 0, 4, 5, [outcome()], ["uav_1"])
    assert auth.verify(KEY, bytearray(sig), 0, 4, 5, [outcome()], ["uav_1"])  # any bytes-like input


# ----------------------------------------------------------------- the verifier
def test_verifier_accepts_genuine_messages_in_sequence_and_rejects_the_rest():
    v = auth.OutcomeVerifier(KEY)
    genuine = [(0, k, k + 1, [outcome(step=k)]) for k in range(3)]
    signed = [(auth.sign(KEY, *m, ["uav_1"]), m) for m in genuine]
    for sig, m in signed:
        assert v.check(sig, *m, ["uav_1"]) is None
    assert v.check(b"", 0, 3, 4, [outcome(performance=1.0)], ["uav_1"]) == auth.UNSIGNED
    assert v.check(b"\0" * 32, 0, 3, 4, [outcome(performance=1.0)], ["uav_1"]) == auth.BAD_SIGNATURE
    forged = auth.sign(b"guessed key guessed key", 0, 3, 4, [outcome(performance=1.0)], ["uav_1"])
    assert v.check(forged, 0, 3, 4, [outcome(performance=1.0)], ["uav_1"]) == auth.BAD_SIGNATURE
    sig, m = signed[1]
    assert v.check(sig, *m, ["uav_1"]) == auth.REPLAYED                 # a captured message again
    assert v.rejected == {auth.UNSIGNED: 1, auth.BAD_SIGNATURE: 2, auth.REPLAYED: 1}
    assert v.rejected_total == 4
    assert v.summary().startswith("4 rejected (")
    # a rejected message did not move the sequence: the next genuine one is accepted
    nxt = (0, 3, 4, [outcome(step=3)])
    assert v.check(auth.sign(KEY, *nxt, ["uav_1"]), *nxt, ["uav_1"]) is None
    # sequences are per run: run 1 starts again at 1
    first = (1, 0, 1, [])
    assert v.check(auth.sign(KEY, *first), *first) is None


def test_verifier_without_key_accepts_everything():
    v = auth.OutcomeVerifier(None)
    assert not v.enabled
    assert v.check(b"", 0, 1, 1, [outcome()]) is None
    assert v.check(b"", 0, 1, 1, [outcome()]) is None
    assert v.rejected_total == 0
