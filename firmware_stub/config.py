"""Strict reading of TOML config files: every error names the file, the key and the problem.

Used for vehicle configs (shared by simulator and controller), scenarios and missions.
Unknown keys are errors, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import difflib
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

_MISSING: Any = object()

# Unit suffixes that betray a non-SI value (the thesis gives inertia in kg mm^2, lengths in mm).
_NON_SI_SUFFIXES = {
    "_mm": "m",
    "_cm": "m",
    "_kg_mm2": "kg_m2",
    "_g": "kg",
    "_deg": "rad",
    "_deg_s": "rad_s",
    "_lb": "kg",
    "_kgf": "n",
}


class ConfigError(Exception):
    """A user mistake in a config file or argument: one line, no traceback."""

    def __init__(self, path: str | Path, key: str, problem: str) -> None:
        self.path = str(path)
        self.key = key
        self.problem = problem
        super().__init__(f"{self.path}: {key}: {problem}" if key else f"{self.path}: {problem}")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax errors into ConfigError."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found (check the path)") from None
    except IsADirectoryError:
        raise ConfigError(path, "", "is a directory, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "", f"not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(path, "", "not a text file") from None


class TableReader:
    """Typed, checked access to one TOML table; `done()` rejects keys nobody asked for."""

    def __init__(self, data: dict[str, Any], path: str | Path, prefix: str = "") -> None:
        if not isinstance(data, dict):
            raise ConfigError(path, prefix or "(top level)", "expected a table")
        self.data = data
        self.path = str(path)
        self.prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """Dotted name of a key, as the user would find it in the file."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, problem: str) -> ConfigError:
        return ConfigError(self.path, self.key(name), problem)

    def has(self, name: str) -> bool:
        return name in self.data

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            for other in self.data:
                if _si_name(other) == name:
                    raise self.error(other, "unknown key" + _unit_hint(other))
            typo = difflib.get_close_matches(name, [k for k in self.data if k not in self._used])
            hint = f" (is {typo[0]} a misspelling of it?)" if typo else f" (add {name} = ...)"
            raise self.error(name, "missing required key" + hint)
        return default

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        non_negative: bool = False,
        maximum: float | None = None,
        hint: str = "",
    ) -> float:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"expected a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not np.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.error(name, f"must be > 0, got {value:g}")
        if non_negative and value < 0:
            raise self.error(name, f"must be >= 0, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"{value:g} is implausibly large (> {maximum:g}){hint}")
        return value

    def integer(self, name: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {value}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {value!r}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: tuple[str, ...] = ()) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {value!r}")
        if choices and value not in choices:
            raise self.error(name, f"{value!r} is not one of {', '.join(choices)}")
        return value

    def vector(
        self,
        name: str,
        length: int | None,
        default: Any = _MISSING,
        *,
        non_negative: bool = False,
        positive: bool = False,
        maximum: float | None = None,
        hint: str = "",
    ) -> np.ndarray:
        value = self._get(name, default)
        if not isinstance(value, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            raise self.error(name, f"expected a list of numbers, got {value!r}")
        if length is not None and len(value) != length:
            raise self.error(name, f"expected {length} numbers, got {len(value)}")
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise self.error(name, "all entries must be finite")
        if positive and np.any(arr <= 0):
            raise self.error(name, f"all entries must be > 0, got {value}")
        if non_negative and np.any(arr < 0):
            raise self.error(name, f"all entries must be >= 0, got {value}{hint}")
        if maximum is not None and np.any(np.abs(arr) > maximum):
            raise self.error(name, f"{value} is implausibly large (> {maximum:g}){hint}")
        return arr

    def table(self, name: str, default: Any = _MISSING) -> TableReader:
        value = self._get(name, default)
        if not isinstance(value, dict):
            raise self.error(name, "expected a table ([" + self.key(name) + "])")
        return TableReader(value, self.path, self.key(name))

    def tables(self, name: str, default: Any = _MISSING) -> list[TableReader]:
        value = self._get(name, default)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(name, "expected an array of tables ([[" + self.key(name) + "]])")
        return [TableReader(v, self.path, f"{self.key(name)}[{i}]") for i, v in enumerate(value)]

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        return self._get(name, default)

    def done(self) -> None:
        """Raise on the first key that was never read (a typo or an unsupported option)."""
        for name in self.data:
            if name not in self._used:
                raise self.error(name, "unknown key" + (_unit_hint(name) or self._known(name)))

    def _known(self, name: str) -> str:
        """The fix for an unknown key: the key it probably meant, else the keys there are."""
        close = difflib.get_close_matches(name, sorted(self._used), n=1)
        if close:
            return f"; did you mean {close[0]}?"
        return f"; remove it (keys here: {', '.join(sorted(self._used)) or 'none'})"


def _si_name(name: str) -> str | None:
    """The SI spelling of a key written with a non-SI unit suffix, else None."""
    for suffix, si in _NON_SI_SUFFIXES.items():
        if name.endswith(suffix):
            return f"{name[: -len(suffix)]}_{si}"
    return None


def _unit_hint(name: str) -> str:
    si = _si_name(name)
    return f" (non-SI unit; this project uses SI: write {si})" if si else ""
