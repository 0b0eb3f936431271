"""The New Era NE-1000 syringe-pump RS-232 command set (the subset fluid_ros uses).

Source: New Era Pump Systems, *NE-1000 Syringe Pump User Manual*, chapter "RS-232
Communications" (basic mode). Documented in msg_docs/pump_protocol.md.

Framing (basic mode): a command is ASCII ``[addr]<CMD>[ <args>]<CR>``; every reply is
``STX addr(2 digits) status [data] ETX`` with STX = 0x02, ETX = 0x03. Status: ``I``
infusing, ``W`` withdrawing, ``S`` stopped, ``P`` paused, ``T`` timed pause, ``U`` user
wait, ``X`` purging, ``A`` alarm (data ``?`` + cause: ``R`` reset, ``S`` stalled/occlusion,
``T`` safe-mode communication timeout, ``E`` program error, ``O`` phase out of range).
Errors in data: ``?`` unrecognised, ``?NA`` not applicable now, ``?OOR`` out of range,
``?COM`` bad packet, ``?IGN`` ignored.

Numbers are at most 4 digits plus a decimal point ("58.33"); rates carry units
``UM`` (µL/min), ``MM`` (mL/min), ``UH`` (µL/h), ``MH`` (mL/h).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

STX, ETX, CR = b'\x02', b'\x03', b'\r'
STATUS = {'I': 'infusing', 'W': 'withdrawing', 'S': 'stopped', 'P': 'paused',
          'T': 'timed pause', 'U': 'user wait', 'X': 'purging', 'A': 'alarm'}
ALARMS = {'R': 'pump reset (power interrupted)', 'S': 'stalled (occlusion or end of travel)',
          'T': 'safe-mode communication timeout', 'E': 'pumping program error',
          'O': 'program phase out of range'}
ERRORS = {'?': 'unrecognised command', '?NA': 'command not applicable now',
          '?OOR': 'value out of range', '?COM': 'invalid communications packet',
          '?IGN': 'command ignored (new phase started)'}
RATE_UNITS_TO_ML_MIN = {'MM': 1.0, 'UM': 1e-3, 'MH': 1.0 / 60.0, 'UH': 1e-3 / 60.0}


class ProtocolError(RuntimeError):
    """A reply that is missing, malformed, or an error/alarm from the pump.

    Parameters
    ----------
    kind : str
        What went wrong: ``timeout``, ``garbled``, ``error``, ``alarm`` or
        ``disconnected``; kept as ``kind``.
    detail : str
        The particulars; the message is ``'kind: detail'``.
    """

    def __init__(self, kind: str, detail: str) -> None:
        super().__init__(f'{kind}: {detail}')
        self.kind = kind            # timeout | garbled | error | alarm | disconnected


def format_number(x: float) -> str:
    """At most 4 significant digits, never rounded *up* (the pump must not exceed the ask).

    Parameters
    ----------
    x : float
        The number, in [0, 10000).

    Returns
    -------
    str
        ``x`` truncated to 4 significant digits (at most 4 digits plus a decimal point),
        without trailing zeros or a trailing decimal point; ``'0'`` for zero.

    Raises
    ------
    ValueError
        When ``x`` is not finite or not in [0, 10000).
    """
    if not (math.isfinite(x) and 0.0 <= x < 10000.0):
        raise ValueError(f'NE-1000 numbers are in [0, 9999], got {x!r}')
    if x == 0.0:
        return '0'
    digits_before = max(1, int(math.floor(math.log10(x))) + 1)
    decimals = max(0, 4 - digits_before)
    scale = 10 ** decimals
    v = math.floor(x * scale + 1e-9) / scale
    text = f'{v:.{decimals}f}'
    return text.rstrip('0').rstrip('.') if '.' in text else text


def rate_command(rate_ml_min: float) -> str:
    """``RAT`` in mL/min (units MM).

    Parameters
    ----------
    rate_ml_min : float
        The rate to set [mL/min].

    Returns
    -------
    str
        The command ``'RAT <rate> MM'``, the rate as :func:`format_number` writes it.

    Raises
    ------
    ValueError
        From :func:`format_number`, for a rate it cannot write.
    """
    return f'RAT {format_number(rate_ml_min)} MM'


def encode(command: str, address: int | None = None) -> bytes:
    """One command line, with optional address (0–99).

    Parameters
    ----------
    command : str
        The command and its arguments, e.g. ``'RAT 58.33 MM'`` (ASCII).
    address : int, optional
        The pump's address, written before the command (not checked here). Default None:
        no address.

    Returns
    -------
    bytes
        ``[addr]<command><CR>``, ASCII.
    """
    prefix = '' if address is None else f'{address:d}'
    return f'{prefix}{command}'.encode('ascii') + CR


def encode_reply(address: int, status: str, data: str = '') -> bytes:
    """One reply frame (used by the stand-in).

    Parameters
    ----------
    address : int
        The pump's address, written as 2 digits.
    status : str
        The status letter (``STATUS``).
    data : str, optional
        The reply's data, e.g. a reading or an error (``ERRORS``). Default ``''``.

    Returns
    -------
    bytes
        ``STX addr status data ETX``.
    """
    return STX + f'{address:02d}{status}{data}'.encode('ascii') + ETX


@dataclass(frozen=True)
class Reply:
    """A parsed reply."""

    address: int
    status: str
    data: str

    @property
    def alarm(self) -> str | None:
        """Alarm cause text if the pump is in alarm."""
        if self.status != 'A':
            return None
        return ALARMS.get(self.data[1:2], f'unknown alarm {self.data!r}')

    @property
    def error(self) -> str | None:
        """Error text if the pump refused the command."""
        return ERRORS.get(self.data) if self.data in ERRORS else None


_FRAME = re.compile(rb'\x02(\d\d)([IWSPTUXA])([ -~]*)\x03')


def parse_reply(frame: bytes) -> Reply:
    """Parse one ``STX .. ETX`` frame; ProtocolError('garbled') otherwise.

    Parameters
    ----------
    frame : bytes
        One whole frame, ``STX`` to ``ETX`` included.

    Returns
    -------
    Reply
        Its address, status letter and data.

    Raises
    ------
    ProtocolError
        Of kind ``garbled``, when ``frame`` is not one reply frame.
    """
    m = _FRAME.fullmatch(frame)
    if not m:
        raise ProtocolError('garbled', f'unexpected reply {frame!r}')
    return Reply(int(m.group(1)), m.group(2).decode(), m.group(3).decode())


_DIS = re.compile(r'I(\d+\.?\d*)W(\d+\.?\d*)(ML|UL)')
_RAT = re.compile(r'(\d+\.?\d*)(MM|UM|MH|UH)')


def parse_dispensed_ml(data: str) -> float:
    """``DIS`` reply data ``I<vol>W<vol><units>`` → infused volume [mL].

    Parameters
    ----------
    data : str
        The ``DIS`` reply's data; units ``ML`` or ``UL``.

    Returns
    -------
    float
        The infused volume [mL] (the withdrawn volume is not returned).

    Raises
    ------
    ProtocolError
        Of kind ``garbled``, when ``data`` is not ``DIS`` data.
    """
    m = _DIS.fullmatch(data)
    if not m:
        raise ProtocolError('garbled', f'unexpected DIS data {data!r}')
    scale = 1.0 if m.group(3) == 'ML' else 1e-3
    return float(m.group(1)) * scale


def parse_rate_ml_min(data: str) -> float:
    """``RAT`` query reply data ``<rate><units>`` → mL/min.

    Parameters
    ----------
    data : str
        The ``RAT`` query reply's data; units ``MM``, ``UM``, ``MH`` or ``UH``.

    Returns
    -------
    float
        The rate [mL/min].

    Raises
    ------
    ProtocolError
        Of kind ``garbled``, when ``data`` is not ``RAT`` data.
    """
    m = _RAT.fullmatch(data)
    if not m:
        raise ProtocolError('garbled', f'unexpected RAT data {data!r}')
    return float(m.group(1)) * RATE_UNITS_TO_ML_MIN[m.group(2)]
