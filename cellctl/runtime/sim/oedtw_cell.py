"""The paper's cell with monitorH on the operator's wrists, as `cellctl demo` runs it.

The demo's cell file is the paper's with `[monitoring]` replaced: OE-DTW over the UDP wrist
stream the simulated operator sends (a free loopback port), against templates from the motion
model written next to the cell file.
"""

from __future__ import annotations

import socket
from pathlib import Path

from cellctl.core.cellfile import load_cell
from cellctl.monitoring.references import write_references
from sim_bus.human_motion import cell_references


def oedtw_cell(paper: Path, where: Path) -> Path:
    """The paper's cell with monitorH on the operator's wrists: OE-DTW over the UDP wrist
    stream the simulated operator sends, against templates written next to the cell file."""
    text = paper.read_text(encoding="utf-8")
    head, sep, _ = text.partition("[monitoring]")
    if not sep:
        raise ValueError(f"{paper}: no [monitoring] section to replace")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    where.mkdir(parents=True, exist_ok=True)
    cell_path = where / paper.name
    rest = text[len(head) + len(sep):]
    after = rest[rest.find("\n["):] if "\n[" in rest else "\n"
    cell_path.write_text(head + '[monitoring]\nmethod = "oedtw"\nremaining = "rate"\n'
                         f'stream = "udp://127.0.0.1:{port}"\nreferences = "references"\n'
                         + after, encoding="utf-8")
    cell = load_cell(cell_path)
    write_references(where / "references", cell_references(cell))
    return cell_path
