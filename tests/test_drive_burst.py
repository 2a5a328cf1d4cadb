"""The emulated drive's link under bursts: lines written back to back beyond its receive buffer are answered one by
one (ok, or err OVERRUN for a line that lost bytes), never merged, and the state is what the accepted lines say; a
client that keeps to the protocol's rx_window loses nothing."""

import pytest

from host.board_session import open_drive
from host.protocol import SEQ_UNKNOWN, SPEC, Reply, encode_request, parse_line

pytestmark = pytest.mark.emu

LINES = 1000


def _amp_deg(i: int) -> float:
    """A distinct amp_deg for each line, within the parameter's 0..38: every accepted line is told apart by its value."""
    return round((i * 7) % 380 / 10.0, 1)


def _replies(line, count: int) -> list[Reply]:
    """The next `count` replies on the line (asynchronous messages skipped), then a quiet link: nothing more."""
    replies = []
    while len(replies) < count:
        raw = line.read_line(1.0)
        assert raw is not None, f"silence after {len(replies)} of {count} replies"
        message = parse_line(raw)
        if isinstance(message, Reply):
            replies.append(message)
    while (raw := line.read_line(0.5)) is not None:
        assert not isinstance(parse_line(raw), Reply), f"a reply more than the lines sent: {raw!r}"
    return replies


def _check_burst(session, replies: list[Reply], seqs: list) -> dict:
    """Each reply belongs to its line (in order): ok with that line's value and seq, or OVERRUN; the drive then holds
    the value of the last accepted line."""
    accepted = []
    for i, (reply, seq) in enumerate(zip(replies, seqs)):
        if reply.ok:
            assert reply.seq == seq and reply.command == "set", (i, reply)
            assert reply.fields["amp_deg"] == pytest.approx(_amp_deg(i)), (i, reply)  # this line's own value
            accepted.append(i)
        else:
            # Only the overrun error: a merged line would have run as whatever it spelled (UNKNOWN_COMMAND, BAD_ARG).
            assert reply.error == "OVERRUN" and reply.seq in (seq, SEQ_UNKNOWN), (i, reply)
    overrun = len(replies) - len(accepted)
    assert accepted and overrun, (len(accepted), overrun)  # the burst did overrun the buffer, and lines got through
    assert session.client.get("amp_deg")["amp_deg"] == pytest.approx(_amp_deg(accepted[-1]))
    return {"accepted": len(accepted), "overrun": overrun}


def test_a_plain_burst_gets_one_reply_per_line_and_none_merged():
    with open_drive(None, "virtual", []) as session:
        line = session.client.line
        burst = b"".join(f"set amp_deg {_amp_deg(i):g}\n".encode() for i in range(LINES))
        line.write_line(burst)  # 1,000 lines, about 17 kB, in one write: 120 times the receive buffer
        replies = _replies(line, LINES)
        _check_burst(session, replies, [None] * LINES)
        assert session.client.status()["state"] == "IDLE"


def test_a_framed_burst_gets_one_reply_per_request_with_its_seq():
    with open_drive(None, "virtual", []) as session:
        line = session.client.line
        seqs = [i % 256 for i in range(LINES)]
        burst = b"".join(encode_request(seq, f"set amp_deg {_amp_deg(i):g}") for i, seq in enumerate(seqs))
        line.write_line(burst)
        replies = _replies(line, LINES)
        counts = _check_burst(session, replies, seqs)
        # A line that lost only its tail still shows its seq; only lines lost whole answer '??'.
        assert any(not r.ok and r.seq == s for r, s in zip(replies, seqs)), counts


def test_pipelined_requests_within_the_window_lose_nothing():
    assert SPEC.rx_window >= SPEC.line_max + 1
    with open_drive(None, "virtual", []) as session:
        client = session.client
        start_s = session.rig.time_s
        replies = client.pipeline([("set", "amp_deg", _amp_deg(i)) for i in range(LINES)])
        pipelined_s = session.rig.time_s - start_s
        assert len(replies) == LINES
        assert all(r.ok for r in replies), [r for r in replies if not r.ok][:3]
        assert [r.fields["amp_deg"] for r in replies] == pytest.approx([_amp_deg(i) for i in range(LINES)])
        assert client.get("amp_deg")["amp_deg"] == pytest.approx(_amp_deg(LINES - 1))
        # The same requests one at a time take longer: the window keeps the link busy both ways.
        start_s = session.rig.time_s
        for i in range(100):
            client.set("amp_deg", _amp_deg(i))
        one_by_one_s = (session.rig.time_s - start_s) * LINES / 100
        assert pipelined_s < one_by_one_s
        mixed = client.pipeline([("status",), ("get",), ("set", "freq_hz", 1.25), ("get", "freq_hz"), ("id",)] * 20)
        assert all(r.ok for r in mixed) and [r.fields["freq_hz"] for r in mixed[3::5]] == [1.25] * 20


def test_the_status_burst_of_the_issue_gets_200_replies():
    # Issue 11 found 13 replies and 20 UNKNOWN_COMMAND for these 200 lines: pieces of lines merged and ran.
    with open_drive(None, "virtual", []) as session:
        session.client.line.write_line(b"status\n" * 200)
        replies = _replies(session.client.line, 200)
        assert all((r.ok and r.command == "status") or r.error == "OVERRUN" for r in replies), replies
        assert any(r.ok for r in replies) and any(not r.ok for r in replies)
