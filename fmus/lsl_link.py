"""Lab Streaming Layer (pylsl) for the live blocks and ``kneecosim stream``: find a stream by
name within a bounded wait, read its channel labels and units, describe an outlet's channels.

An LSL stream carries ``channel_count`` values per sample and a timestamp on the LSL clock
(``pylsl.local_clock``, the monotonic clock of the machine that stamps it); its ``desc`` holds a
``channels`` element with one ``channel`` (``label``, ``unit``, ``type``) per value, the XDF
convention EMG amplifiers' LSL apps follow.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: The stream ``kneecosim stream`` publishes and ``aan_live``'s inlet reads unless told otherwise.
DEFAULT_EMG_STREAM = "kneecosim-emg"
#: The stream ``aan_live``'s outlet publishes the orthosis command on.
DEFAULT_COMMAND_STREAM = "kneecosim-command"


class StreamNotFound(LookupError):
    """No LSL stream of that name appeared within the wait."""


_CONFIGURED: list[bool] = []


def pylsl() -> Any:
    """The pylsl module (imported on first use: liblsl starts threads when loaded), its log
    kept to fatal errors (a lost stream is reported by the block that reads it)."""
    import pylsl as lsl

    if not _CONFIGURED:
        _CONFIGURED.append(True)
        lsl.set_config_content("[log]\nlevel = -3\n")
    return lsl


def find_stream(name: str, timeout: float, stream_type: str = "") -> Any:
    """The ``StreamInfo`` of the stream called ``name`` (and of ``stream_type``, if given).

    Raises
    ------
    StreamNotFound
        None appeared within ``timeout`` seconds.
    """
    lsl = pylsl()
    predicate = f"name='{_quoted(name)}'"
    if stream_type:
        predicate += f" and type='{_quoted(stream_type)}'"
    found = lsl.resolve_bypred(predicate, 1, max(0.0, float(timeout)))
    if not found:
        kind = f" of type '{stream_type}'" if stream_type else ""
        raise StreamNotFound(
            f"LSL stream '{name}'{kind} not found within {timeout:g} s (start it, e.g. "
            f"'kneecosim stream RECORDING --name {name}', or name another stream)"
        )
    return found[0]


def _quoted(text: str) -> str:
    if "'" in text:
        raise ValueError(f"an LSL stream name or type may not contain a quote: {text!r}")
    return text


def channel_labels(info: Any) -> tuple[list[str], list[str]]:
    """(labels, units) of a stream's channels; ``ch1``.. and "" where its description has none
    (``info`` in full: an inlet's ``info()``, not what a resolver returns)."""
    labels, units = [], []
    channel = info.desc().child("channels").child("channel")
    for k in range(info.channel_count()):
        label = channel.child_value("label") if not channel.empty() else ""
        unit = channel.child_value("unit") if not channel.empty() else ""
        labels.append(label or f"ch{k + 1}")
        units.append(unit)
        channel = channel.next_sibling() if not channel.empty() else channel
    return labels, units


def stream_info(
    name: str,
    stream_type: str,
    labels: Sequence[str],
    units: Sequence[str],
    rate: float,
    source_id: str,
    kinds: Sequence[str] | None = None,
) -> Any:
    """A double-precision ``StreamInfo`` whose description names each channel and its unit."""
    lsl = pylsl()
    info = lsl.StreamInfo(name, stream_type, len(labels), rate, lsl.cf_double64, source_id)
    channels = info.desc().append_child("channels")
    for k, label in enumerate(labels):
        ch = channels.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", units[k] if k < len(units) else "")
        ch.append_child_value("type", (kinds[k] if kinds else "") or stream_type)
    return info


def split_list(text: str) -> list[str]:
    """'a, b,c' -> ['a', 'b', 'c'] (empty items dropped)."""
    return [item.strip() for item in text.split(",") if item.strip()]
