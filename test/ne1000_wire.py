"""An NE-1000 wire parser written from the manual, independent of fluid_ros.pump.ne1000.

Commands (manual, "RS-232 protocol"): ``[addr]CMD [data]`` + CR, addr 0–99 optional;
``RAT`` takes a number of at most 4 digits (one decimal point, counted apart) and an
optional unit: ``UM`` µL/min, ``MM`` mL/min, ``UH`` µL/h, ``MH`` mL/h. Replies:
STX (0x02), two address digits, one status character (I W S P T U X A), optional data,
ETX (0x03).
"""

from __future__ import annotations

import re

_UNIT_TO_ML_MIN = {'UM': 0.001, 'MM': 1.0, 'UH': 0.001 / 60.0, 'MH': 1.0 / 60.0}
_COMMAND = re.compile(r'(\d{0,2})([A-Z]{3})(?: (.*))?')
_NUMBER = re.compile(r'(\d+\.?\d*|\.\d+)')


def parse_command(raw: str) -> tuple[str, list[str]]:
    """``(mnemonic, arguments)`` of one command line (without CR); ValueError if malformed."""
    m = _COMMAND.fullmatch(raw)
    if not m or (m.group(1) and int(m.group(1)) > 99):
        raise ValueError(f'not an NE-1000 command: {raw!r}')
    return m.group(2), (m.group(3) or '').split()


def rat_ml_min(args: list[str]) -> float:
    """The rate a ``RAT`` command sets [mL/min]; ValueError if the manual forbids it."""
    if not 1 <= len(args) <= 2 or not _NUMBER.fullmatch(args[0]):
        raise ValueError(f'RAT: bad argument {args!r}')
    if len(args[0].replace('.', '')) > 4:
        raise ValueError(f'RAT: {args[0]!r} has more than 4 digits')
    unit = args[1] if len(args) == 2 else 'MM'
    if unit not in _UNIT_TO_ML_MIN:
        raise ValueError(f'RAT: unknown unit {unit!r}')
    return float(args[0]) * _UNIT_TO_ML_MIN[unit]


def check_reply(frame: bytes) -> str:
    """The status character of a well-formed reply frame; ValueError otherwise."""
    if len(frame) < 5 or frame[0] != 0x02 or frame[-1] != 0x03:
        raise ValueError(f'reply not framed by STX/ETX: {frame!r}')
    body = frame[1:-1].decode('ascii')
    if not (body[:2].isdigit() and body[2] in 'IWSPTUXA'):
        raise ValueError(f'reply without address and status: {frame!r}')
    return body[2]


_DIS = re.compile(r'I(\d+\.?\d*|\.\d+)W(\d+\.?\d*|\.\d+)(ML|UL)')


def dis_ml(data: str) -> float:
    """The infused volume of a ``DIS`` reply's data, ``I<infused>W<withdrawn><units>`` [mL]."""
    m = _DIS.fullmatch(data)
    if not m:
        raise ValueError(f'DIS: bad reply data {data!r}')
    return float(m.group(1)) * (1.0 if m.group(3) == 'ML' else 0.001)
