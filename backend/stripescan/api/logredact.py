"""No token in any log line, at any level (issue 21).

Two nets, applied to every log record of the process as it is made (a log record
factory, so every logger is covered: uvicorn's access and error logs, the websockets
library's debug lines of every handshake header, the workstation's own):

- the workstation's token itself, in every form a request can carry it (as is,
  percent-encoded once or twice, base64url as in the websocket subprotocol) is replaced
  by ``[redacted]`` wherever it appears, whatever the header or parameter;
- the value of any query parameter named ``token``, also when the name is
  percent-encoded (``?to%6Ben=``, which the token check decodes and accepts) or the
  whole query sits percent-encoded inside another parameter (the 3D view's
  ``?websocket=``), is written ``token=[redacted]``, right or wrong.
"""

from __future__ import annotations

import base64
import logging
import re
import threading
from typing import Any
from urllib.parse import quote, quote_plus

from pydantic import SecretStr

REDACTED = "[redacted]"


def _name(encoded_percent: str) -> str:
    """A regex for ``token`` with each letter plain or percent-encoded (``%`` itself
    written as ``encoded_percent``)."""
    return "".join(f"(?:{c}|{encoded_percent}{ord(c):02x})" for c in "token")


_TOKEN_RE = re.compile(
    rf"(?i)((?:^|[?&;]){_name('%')}=)[^&;\s\"]*"
    rf"|((?:%3F|%26){_name('%25')}%3D)(?:(?!%26)[^&\s\"])*")


def token_forms(token: str) -> list[str]:
    """The token as a log line may show it, longest first."""
    b64 = base64.urlsafe_b64encode(token.encode()).decode()
    once = quote(token, safe="")
    forms = {token, once, quote(once, safe=""), quote(token), quote_plus(token), b64,
             b64.rstrip("=")}
    return sorted((f for f in forms if f), key=len, reverse=True)


class TokenRedactor:
    """The tokens to take out of log lines (every form of each), and the redaction."""

    def __init__(self) -> None:
        self._forms: tuple[str, ...] = ()
        self._lock = threading.Lock()

    def add(self, token: str) -> None:
        """Take ``token`` out of every line from now on, in each of its forms."""
        with self._lock:
            forms = set(self._forms) | set(token_forms(token))
            self._forms = tuple(sorted(forms, key=len, reverse=True))

    def redact(self, text: str) -> str:
        """``text`` without the tokens and with every ``token=`` value replaced."""
        for form in self._forms:  # a tuple, replaced whole: no lock on the log path
            if form in text:
                text = text.replace(form, REDACTED)
        return _TOKEN_RE.sub(lambda m: (m.group(1) or m.group(2)) + REDACTED, text)


def installed_redactor() -> TokenRedactor | None:
    """The redactor of this process's log record factory, when one is installed."""
    redactor = getattr(logging.getLogRecordFactory(), "stripescan_redactor", None)
    return redactor if isinstance(redactor, TokenRedactor) else None


def redact(text: str) -> str:
    """``text`` as the installed redactor writes it (only ``token=`` values when none is
    installed)."""
    return (installed_redactor() or TokenRedactor()).redact(text)


def redact_record(record: logging.LogRecord, redactor: TokenRedactor | None = None) -> None:
    """Redact a record's message and arguments in place (uvicorn's access formatter
    takes the path from its arguments, so they stay a tuple)."""
    clean = (redactor or installed_redactor() or TokenRedactor()).redact

    def arg(value: Any) -> Any:
        if isinstance(value, str):
            return clean(value)
        if value is None or isinstance(value, int | float | bool):
            return value
        text = str(value)
        cleaned = clean(text)
        return value if cleaned == text else cleaned

    if isinstance(record.msg, str):
        record.msg = clean(record.msg)
    if isinstance(record.args, tuple):
        record.args = tuple(arg(a) for a in record.args)
    elif isinstance(record.args, dict):
        record.args = {k: arg(v) for k, v in record.args.items()}


class RedactTokens(logging.Filter):
    """:func:`redact_record` as a filter, for handlers set up elsewhere."""

    def filter(self, record: logging.LogRecord) -> bool:
        redact_record(record)
        return True


def redact_tokens_in_logs(token: SecretStr | str | None = None) -> TokenRedactor:
    """Redact every log record the process makes from now on (the record factory is
    wrapped once), and ``token`` in every form (each token given is remembered)."""
    redactor = installed_redactor()
    if redactor is None:
        redactor = TokenRedactor()
        factory = logging.getLogRecordFactory()

        def make(*args: Any, **kwargs: Any) -> logging.LogRecord:
            record = factory(*args, **kwargs)
            redact_record(record, redactor)
            return record

        make.stripescan_redactor = redactor  # type: ignore[attr-defined]
        logging.setLogRecordFactory(make)
    if token is not None:
        redactor.add(token.get_secret_value() if isinstance(token, SecretStr) else token)
    return redactor
