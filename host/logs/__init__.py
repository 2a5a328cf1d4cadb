"""Logger files: the block format (format), the self-describing header (header), reading (parse), export (export)."""

from host.logs.format import LogFormatError
from host.logs.header import Field, Header, StreamSchema
from host.logs.parse import Event, Log, ParseReport, Skip, Stream, parse_log, read_log

__all__ = [
    "Event",
    "Field",
    "Header",
    "Log",
    "LogFormatError",
    "ParseReport",
    "Skip",
    "Stream",
    "StreamSchema",
    "parse_log",
    "read_log",
]
