"""Studies on top of the FMUs and the master: the monolithic reference, accuracy, harmonic
balance and Floquet analysis, and their reports."""
from __future__ import annotations

import hashlib
from pathlib import Path


def source_digest(*modules: str) -> str:
    """sha256 (16 hex digits) of these modules' source (file names in flapfsi/studies/), read once
    while they are unchanged: part of the key of a result kept on disk, so that changed code works
    it out anew."""
    from flapfsi.orchestrator.filecache import KNOWN
    files = [Path(__file__).parent / m for m in modules]
    return KNOWN.of_files("studies source", files, lambda: hashlib.sha256(
        b"".join(p.read_bytes() for p in files)).hexdigest()[:16])
