"""Studies on top of the FMUs and the master: the monolithic reference, accuracy, harmonic
balance and Floquet analysis, and their reports."""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path


@functools.cache
def source_digest(*modules: str) -> str:
    """sha256 (16 hex digits) of these modules' source (file names in flapfsi/studies/), read once
    per process: part of the key of a result kept on disk, so that changed code works it out anew."""
    here = Path(__file__).parent
    return hashlib.sha256(b"".join((here / m).read_bytes() for m in modules)).hexdigest()[:16]
