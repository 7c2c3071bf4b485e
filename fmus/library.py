"""flapfsi's built-in FMUs for scenario files: ``kinematics``, ``bet`` and ``structure``.

A scenario names them instead of ``.fmu`` paths and gives the wing in ``[wing] file = ...``.
They are built on demand for that wing and reused while the source and the wing are unchanged:
first ``build/fmus/`` (what ``flapfsi build`` makes), else ``build/fmus/cache/<key>/``.
"""
from __future__ import annotations

from pathlib import Path

from .build import ROLES, build_key, built_fmus, built_or_build
from .wing import WingFileError, WingModel

REPO = Path(__file__).resolve().parents[1]
DEFAULT_WING = REPO / "scenarios" / "wings" / "hawkmoth.npz"
DEFAULT_BUILD = Path("build") / "fmus"
PAPER_TABLE = REPO / "scenarios" / "tables" / "paper_table4_cfd.csv"


def default_table(wing: Path) -> Path | None:
    """The table the table FMU ships by default: the paper's Table 4, if it fits the wing's modes."""
    from .aero_table import TableError, read_table
    try:
        read_table(PAPER_TABLE, WingModel.load(wing))
    except (TableError, WingFileError):
        return None
    return PAPER_TABLE


class FlapFsiLibrary:
    section = "wing"
    builtin_names = tuple(ROLES)

    def __init__(self, build_root: Path = DEFAULT_BUILD):
        self.build_root = Path(build_root)

    @staticmethod
    def wing_path(table: dict, base_dir: Path) -> Path:
        return (Path(base_dir) / table["file"]).resolve() if "file" in table else DEFAULT_WING

    def check_section(self, table: dict, base_dir: Path) -> list[tuple[str, str]]:
        for key in table:
            if key != "file":
                return [(key, "unknown key; expected file")]
        if "file" in table and not isinstance(table["file"], str):
            return [("file", f"expected a path to a wing .npz file, got {table['file']!r}")]
        try:
            WingModel.load(self.wing_path(table, base_dir))
        except WingFileError as exc:
            return [("file", str(exc))]
        return []

    def identity(self, table: dict, base_dir: Path) -> str:
        """What the built-in FMUs of a scenario depend on: the shipped source and the wing's bytes."""
        return build_key(self.wing_path(table, base_dir))

    def resolve(self, table: dict, base_dir: Path, names: set[str]) -> dict[str, Path]:
        wing = self.wing_path(table, base_dir)
        found = built_fmus(wing, self.build_root)
        if found is None:
            found = built_or_build(wing, self.build_root / "cache" / build_key(wing), table=default_table(wing))
        return {n: found[n] for n in names}
