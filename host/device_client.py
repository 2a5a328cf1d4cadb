"""What both boards' clients share: framed requests with sequence numbers and CRCs, replies matched to them,
asynchronous messages kept aside, and the rules for sending a request again."""

from __future__ import annotations

import collections

from host import protocol
from host.protocol import Identify, Notice, ProtocolError, Reply
from host.transport import SerialLine, TransportError

RETRIES = 2  # re-sends of a request the board received corrupted, or (when repeatable) whose reply was lost
# Errors a corrupted request line earns, or one that lost bytes in the board's receive buffer (OVERRUN, when another
# program wrote to the port too): the request never ran, so it is sent again.
TRANSPORT_ERRORS = frozenset({"BAD_CHAR", "BAD_FRAME", "BAD_CRC", "TOO_LONG", "OVERRUN"})


class DeviceClient:
    """Talks to one board over a SerialLine with its protocol codec. identify() must succeed before anything else.

    A subclass names the board (for messages), its error class, and the commands that may run twice when a reply is
    lost (repeatable); it may keep more kinds of asynchronous message by overriding _keep().
    """

    board = "board"
    error_class: type[ProtocolError] = ProtocolError
    repeatable: frozenset[str] = frozenset()

    def __init__(self, line: SerialLine, codec: protocol.Protocol, reply_timeout_s: float = 2.0):
        self.line = line
        self.codec = codec
        self.reply_timeout_s = reply_timeout_s
        self._seq = 0
        self.notices: collections.deque[Notice] = collections.deque(maxlen=1000)
        self.identity: Identify | None = None

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % 256
        return self._seq

    def _keep(self, message) -> None:
        """Keep an asynchronous message (notices here; a subclass may keep more)."""
        if isinstance(message, Notice):
            self.notices.append(message)

    def _parse(self, raw: bytes):
        """A line decoded, or "garbled". After binary data a reply may follow bytes with no newline between: the
        frame is then looked for from each '$'."""
        start = 0
        while True:
            try:
                message = self.codec.parse_line(raw[start:])
            except ProtocolError:
                start = raw.find(b"$", start + 1)
                if start < 0:
                    return "garbled"
                continue
            self._keep(message)
            return message

    def poll(self, timeout_s: float):
        """The next decodable line, or None at the timeout; asynchronous messages are kept too."""
        raw = self.line.read_line(timeout_s)
        return None if raw is None else self._parse(raw)

    def _build(self, seq: int, command: str, *args) -> bytes:
        try:
            return self.codec.build_request(seq, command, *args)
        except ProtocolError as exc:
            raise self.error_class(f"cannot send '{' '.join([command, *map(str, args)])}': {exc}", error=exc.error) from None

    def _send(self, command: str, *args) -> int:
        seq = self._next_seq()
        self.line.write_line(self._build(seq, command, *args))
        return seq

    def request(self, command: str, *args, timeout_s: float | None = None) -> Reply:
        """Send one framed request and return its ok reply; error_class for an err reply, TransportError on silence.

        A request the board got corrupted is sent again; so is one whose reply was lost or garbled, when running it
        twice does no harm (a repeatable command).
        """
        timeout_s = self.reply_timeout_s if timeout_s is None else timeout_s
        for attempt in range(RETRIES + 1):
            seq = self._send(command, *args)
            message = self._await_reply(seq, timeout_s)
            if message is None:
                if command in self.repeatable and attempt < RETRIES:
                    continue
                raise TransportError(f"no answer from the {self.board} on {self.line.port} to '{command}' within {timeout_s:g} s")
            if message.ok:
                return message
            if message.error in TRANSPORT_ERRORS and attempt < RETRIES:
                continue
            raise self.error_class(
                f"the {self.board} refused '{' '.join([command, *map(str, args)])}': {message.error} {message.message}".rstrip(),
                error=message.error,
            )
        raise AssertionError("unreachable")

    def pipeline(self, requests, timeout_s: float | None = None) -> list[Reply]:
        """Send many requests without waiting for each reply, and return their replies in order (err replies too:
        check `.ok`); TransportError when one does not come within timeout_s of the one before.

        requests: (command, *args) tuples. Every request is built (and checked against the spec) before the first is
        sent. The sender's rule of the protocol (docs/protocol.md, "Sending many requests"): at most the board's
        rx_window bytes of requests are unanswered at any time, so its receive buffer always has room and no byte is
        lost; a board whose spec gives no window gets one request at a time.
        """
        timeout_s = self.reply_timeout_s if timeout_s is None else timeout_s
        window = self.codec.spec.rx_window
        first = self._seq
        lines = [self._build((first + 1 + i) % 256, *request) for i, request in enumerate(requests)]
        replies: list[Reply] = []
        unanswered: collections.deque[tuple[int, int]] = collections.deque()  # (seq, bytes) in the order sent
        in_flight = 0
        for line in lines:
            while unanswered and in_flight + len(line) > window:
                in_flight -= self._pipeline_reply(unanswered, replies, timeout_s)
            seq = self._next_seq()
            self.line.write_line(line)
            unanswered.append((seq, len(line)))
            in_flight += len(line)
        while unanswered:
            self._pipeline_reply(unanswered, replies, timeout_s)
        return replies

    def _pipeline_reply(self, unanswered, replies: list[Reply], timeout_s: float) -> int:
        """Wait for the oldest unanswered request's reply, keep it; returns that request's size in bytes."""
        seq, size = unanswered.popleft()
        reply = self._await_reply(seq, timeout_s)
        if reply is None:
            raise TransportError(
                f"no answer from the {self.board} on {self.line.port} to request {seq:02X} "
                f"within {timeout_s:g} s ({len(replies)} of a pipeline answered)"
            )
        replies.append(reply)
        return size

    def _await_reply(self, seq: int, timeout_s: float) -> Reply | None:
        """The reply carrying seq; None at the timeout, or as soon as a garbled line carrying seq shows it was lost."""
        deadline = self.line.now() + timeout_s
        while (left := deadline - self.line.now()) > 0:
            raw = self.line.read_line(left)
            if raw is None:
                return None
            message = self._parse(raw)
            if isinstance(message, Reply) and message.seq == seq:
                return message
            if message == "garbled" and protocol.frame_seq(raw) == seq:
                return None
        return None

    def wait_boot(self, timeout_s: float) -> bool:
        """Wait for the board's boot message (so the first request is not sent before it listens); True if seen."""
        deadline = self.line.now() + timeout_s
        while not any(n.kind == "boot" for n in self.notices):
            left = deadline - self.line.now()
            if left <= 0:
                return False
            self.poll(min(0.1, left))
        return True

    # ---- the commands both boards have
    def identify(self, params=None) -> Identify:
        """Ask who it is; refuse another board, another protocol version, or (given params) other rig constants."""
        identity = Identify.from_reply(self.request("id"))
        self.codec.check_identify(identity, params)
        self.identity = identity
        return identity

    def status(self) -> dict:
        """The board's status fields (its spec's `status` reply)."""
        return dict(self.request("status").fields)

    def get(self, name: str | None = None) -> dict:
        """One parameter, or all of them."""
        return dict(self.request("get", *([name] if name else [])).fields)

    def _checked(self, name: str, value: float) -> float | int:
        """The value as the board would store it; the board's error class (unknown name, bad value) otherwise."""
        param = self.codec.params.get(name)
        if param is None:
            raise self.error_class(
                f"unknown {self.board} parameter '{name}' (known: {', '.join(self.codec.params)})", error="UNKNOWN_PARAM"
            )
        try:
            return param.check(value)
        except ProtocolError as exc:
            raise self.error_class(str(exc), error=exc.error) from None

    def set(self, name: str, value: float) -> dict:
        """Set one parameter, checked against the spec first so a bad value never reaches the board."""
        return dict(self.request("set", name, self._checked(name, value)).fields)

    def set_all(self, values: list[tuple[str, float]]) -> dict:
        """Set several parameters, all or none: every name and value is checked against the spec before anything is
        sent; if the board still refuses one, the ones already set get their old values back (read first) and the
        error says so. Returns what the board reported for each."""
        names = [name for name, _ in values]
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise self.error_class(f"{', '.join(twice)} given more than once", error="BAD_ARG")
        checked = [(name, self._checked(name, value)) for name, value in values]
        before = self.get()
        done: list[str] = []
        result: dict = {}
        try:
            for name, value in checked:
                result.update(self.request("set", name, value).fields)
                done.append(name)
        except (ProtocolError, TransportError) as exc:
            failed_back = []
            for name in reversed(done):
                try:
                    self.request("set", name, self._checked(name, float(before[name])))
                except (ProtocolError, TransportError):
                    failed_back.append(name)
            undo = (
                f"; putting back {', '.join(failed_back)} failed too: check `landfish {self.board} params`"
                if failed_back
                else "; nothing was changed"
            )
            raise self.error_class(f"{exc}{undo}", error=getattr(exc, "error", None)) from None
        return result

    def save(self) -> None:
        """Keep the parameters in EEPROM."""
        self.request("save")
