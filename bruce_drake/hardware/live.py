"""The live status line: one compact line from an lcmt_bruce_status, for the
driver's terminal and for ``bruce-drake monitor`` (the same text in both)."""

from __future__ import annotations

_STATES = {0: "DISABLED", 1: "ENABLED", 2: "DAMP", 3: "FAULT"}


def status_line(msg, rate_hz: float) -> str:
    """rate [Hz, measured by the caller], state (and the reason's text while not
    ENABLED), the counters that mean trouble, the worst node's reply age."""
    ages = list(msg.node_age)
    worst = max(range(len(ages)), key=ages.__getitem__) if ages else 0
    node = "sense" if worst == len(ages) - 1 else str(worst + 1)
    age = ages[worst] if ages else float("inf")
    state = _STATES.get(msg.driver_state, str(msg.driver_state))
    why = f" ({msg.reason_text})" if msg.driver_state != 1 and msg.reason_text else ""
    age_text = "none" if age >= 1e8 else f"{1e3 * age:.1f} ms"
    return (f"{rate_hz:6.1f} Hz  {state}{why}  stale {msg.replies_stale}  missing {msg.replies_missing}  "
            f"rejected {msg.frames_rejected}  bus errors {msg.bus_errors}  skipped {msg.ticks_skipped}  "
            f"cmd stale {msg.commands_stale}  worst reply {age_text} (node {node})")
