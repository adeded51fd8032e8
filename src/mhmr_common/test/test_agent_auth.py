"""mhmr_common.agent_auth: agent keys, canonical bytes, the replay window, the verifier."""
import stat

import pytest

from mhmr_common import agent_auth as aa
from mhmr_common.config import ConfigError

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))
KEYS = {"uav_1": KEY, "ugv_1": OTHER}


# ----------------------------------------------------------------- keys
def test_agent_keys_are_private_one_per_agent_and_read_back(tmp_path):
    paths = aa.new_agent_keys(tmp_path / "keys", ["human_1", "uav_1"])
    assert paths == {"human_1": tmp_path / "keys" / "human_1.key", "uav_1": tmp_path / "keys" / "uav_1.key"}
    assert stat.S_IMODE((tmp_path / "keys").stat().st_mode) == 0o700
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in paths.values())
    keys = aa.read_agent_keys(tmp_path / "keys", ["human_1", "uav_1"])
    assert len(keys["uav_1"]) == 32 and keys["uav_1"] != keys["human_1"]
    with pytest.raises(ConfigError, match=r"agent_key_dir: cannot read .*ugv_1.key"):
        aa.read_agent_keys(tmp_path / "keys", ["ugv_1"])


# ----------------------------------------------------------------- canonical bytes and HMAC
def test_canonical_bytes_are_the_documented_ascii():
    assert aa.canonical_action(0, 41, 17, 2, "uav_1", 1, 7, False) == (
        b"mhmr-action-v1 run=0 step=41 sequence=17 agent=2 agent_id=uav_1 action=1 poi_id=7 refused=0")
    assert aa.canonical_action(3, 0, 1, 0, "human_1", 2, -1, True) == (
        b"mhmr-action-v1 run=3 step=0 sequence=1 agent=0 agent_id=human_1 action=2 poi_id=-1 refused=1")
    assert aa.canonical_ready(0, "/uav_1/agent", 2, 18) == (
        b"mhmr-ready-v1 run=0 node=/uav_1/agent contract_version=2 sequence=18")
    assert aa.canonical_request(0, 41, 19, "uav_1", 7) == b"mhmr-attempt-v1 run=0 step=41 sequence=19 agent_id=uav_1 poi_id=7"


def test_a_name_that_could_break_the_fields_apart_has_no_canonical_form():
    for bad in ("uav_1 action=1", "", "uav/1", "1uav"):
        with pytest.raises(ValueError, match="agent_id"):
            aa.canonical_action(0, 1, 1, 2, bad, 0, 0, False)
    with pytest.raises(ValueError, match="node"):
        aa.canonical_ready(0, "/uav_1/agent extra", 2, 1)


def test_signature_is_hmac_sha256_of_the_canonical_bytes():
    # computed independently: printf '%s' '<bytes>' | openssl dgst -sha256 -mac HMAC -macopt hexkey:0001...1f
    assert aa.sign(KEY, aa.canonical_action(0, 41, 17, 2, "uav_1", 1, 7, False)).hex() == (
        "f2444990f3e77701cdb9c24cb8629ffac392f4acaf6efa38b76fd737a2130875")


# ----------------------------------------------------------------- replay window
def test_replay_window_accepts_each_number_once_and_nothing_too_old():
    w = aa.ReplayWindow(size=4)
    assert not w.accept(0)                       # numbers start at 1
    assert w.accept(5) and (w.highest, w.bits) == (5, 0b1)
    assert not w.accept(5)                       # the same again
    assert w.accept(3) and w.bits == 0b101       # late but unseen, within 4 of 5
    assert not w.accept(3)
    assert not w.accept(1)                       # 5 - 1 = 4: outside the window
    assert w.accept(7) and (w.highest, w.bits) == (7, 0b10101 & 0b1111)
    assert w.accept(100) and w.bits == 1         # a jump clears the window
    assert not w.accept(99 - 3)
    assert aa.ReplayWindow.from_state(w.state(), 4).state() == w.state()


def test_sequence_counter_increases_and_starts_above_an_earlier_process():
    now = [5_000_000_000]
    c = aa.SequenceCounter(clock=lambda: now[0])
    assert [c.next(), c.next(), c.next()] == [5_000_000, 5_000_001, 5_000_002]
    now[0] += 10_000                             # 10 us later
    assert c.next() == 5_000_010
    restarted = aa.SequenceCounter(clock=lambda: now[0] + 1_000_000_000)
    assert restarted.next() > c.last


# ----------------------------------------------------------------- verifier
def signed_action(key=KEY, run=0, step=41, sequence=17, agent=2, agent_id="uav_1", action=1, poi_id=7, refused=False):
    fields = dict(run=run, step=step, sequence=sequence, agent=agent, agent_id=agent_id, action=action,
                  poi_id=poi_id, refused=refused)
    return fields, aa.sign(key, aa.canonical_action(**fields))


def test_verifier_rejects_unsigned_forged_replayed_and_wrong_agent_actions():
    v = aa.AgentVerifier(KEYS)
    fields, sig = signed_action()
    assert v.check_action("uav_1", **fields, signature=b"") == aa.UNSIGNED
    assert v.check_action("uav_1", **fields, signature=bytes(32)) == aa.BAD_SIGNATURE
    assert v.check_action("uav_1", **{**fields, "poi_id": 8}, signature=sig) == aa.BAD_SIGNATURE  # altered
    assert v.check_action("uav_1", **fields, signature=sig) is None
    assert v.check_action("uav_1", **fields, signature=sig) == aa.REPLAYED
    assert v.check_action("ugv_1", **fields, signature=sig) == aa.WRONG_AGENT   # uav_1's action on ugv_1's topic
    forged, forged_sig = signed_action(key=OTHER)       # ugv_1's key, uav_1's name
    assert v.check_action("uav_1", **{**forged, "sequence": 18}, signature=forged_sig) == aa.BAD_SIGNATURE
    assert v.check_action("uav_9", **fields, signature=sig) == aa.WRONG_AGENT  # a topic of no known agent
    assert v.check_action("uav_1", **{**fields, "agent_id": "uav_9"}, signature=sig) == aa.BAD_SIGNATURE
    later, later_sig = signed_action(sequence=30, step=42)
    assert v.check_action("uav_1", **later, signature=later_sig) is None
    # another run has its own window; a restored verifier remembers what it accepted
    other_run, other_sig = signed_action(run=1)
    assert v.check_action("uav_1", **other_run, signature=other_sig) is None
    restored = aa.AgentVerifier(KEYS)
    restored.load_state_dict(v.state_dict())
    assert restored.check_action("uav_1", **later, signature=later_sig) == aa.REPLAYED
    restored.forget_run(1)
    assert set(k[1] for k in restored.windows) == {1}


def test_verifier_checks_readies_and_requests_in_their_own_windows():
    v = aa.AgentVerifier(KEYS)
    ready = aa.sign(KEY, aa.canonical_ready(0, "/uav_1/agent", 2, 17))
    request = aa.sign(KEY, aa.canonical_request(0, 41, 17, "uav_1", 7))
    assert v.check_ready("uav_1", 0, "/uav_1/agent", 2, 17, ready) is None
    assert v.check_ready("uav_1", 0, "/uav_1/agent", 2, 17, ready) == aa.REPLAYED
    assert v.check_ready("uav_1", 0, "/uav_1/agent", 3, 18, ready) == aa.BAD_SIGNATURE
    assert v.check_request("uav_1", 0, 41, 17, 7, request) is None       # same number, another kind
    assert v.check_request("uav_1", 0, 41, 17, 7, request) == aa.REPLAYED
    assert v.check_request("ugv_1", 0, 41, 18, 7, b"") == aa.UNSIGNED
    assert v.check_request("uav_1", 0, 41, 18, 7, ready) == aa.BAD_SIGNATURE


def test_verifier_without_keys_accepts_everything_and_signer_without_key_signs_nothing():
    v = aa.AgentVerifier(None)
    assert not v.enabled and v.check_action("uav_1", *[0] * 4, "x y", 0, 0, False, b"") is None
    seq, sig = aa.AgentSigner(None).action(0, 1, 2, "uav_1", 0, 0, False)
    assert seq > 0 and sig == b""


def test_signer_and_verifier_agree():
    signer, v = aa.AgentSigner(KEY), aa.AgentVerifier(KEYS)
    seq, sig = signer.action(0, 5, 2, "uav_1", 0, 3, False)
    assert v.check_action("uav_1", 0, 5, seq, 2, "uav_1", 0, 3, False, sig) is None
    seq2, sig2 = signer.ready(0, "/uav_1/agent", 2)
    assert seq2 > seq and v.check_ready("uav_1", 0, "/uav_1/agent", 2, seq2, sig2) is None
    seq3, sig3 = signer.request(0, 5, "uav_1", 3)
    assert seq3 > seq2 and v.check_request("uav_1", 0, 5, seq3, 3, sig3) is None
