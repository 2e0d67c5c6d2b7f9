"""A short human summary of a detection (what `pipevision detect` prints without --json)."""

from __future__ import annotations

from typing import Any


def format_detection(doc: dict[str, Any]) -> str:
    """A few lines summing up a `detect --json` object (`Detection.to_json()`)."""
    diag = doc["diagnostics"]
    if not doc["detected"]:
        return f"no pipe: {diag['failed_stage']} stage: {diag['reason']}"

    def v(x: list[float] | None) -> str:
        return "-" if x is None else "(" + ", ".join(f"{c:+.3f}" for c in x) + ")"

    lines = [
        f"pipe axis through {v(doc['axis_point'])} m, direction {v(doc['axis_dir'])} "
        f"(cameras: {diag['axis']['cameras']}, {diag['axis']['planes']} planes)",
        f"end point {v(doc['end_point'])} m" if doc["end_point"] else "no end seen",
        "T_cam_pipe: "
        + ("given (--json prints it)" if doc["T_cam_pipe"] else diag.get("frames", "-")),
        f"time {diag['times_ms']['total']:.1f} ms",
    ]
    return "\n".join(lines)
