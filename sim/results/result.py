"""The result of one simulation run: logged time series, the run's inputs, and what derives from
them (metrics, plots, files on disk).

A :class:`SimulationResult` holds the signals logged once per control period together with the
scenario, the parameters, the controller and the backend that produced them, so that a saved
folder is a self-contained record of the run. Derived quantities are computed on demand from the
stored data, as qpsolvers' ``Solution`` does for residuals.

A saved folder holds:

============== ==============================================================================
signals.npz    every signal, bit-exact (NumPy archive, no pickles)
signals.csv    one column per scalar component (``t`` first, then e.g. ``F_hm_x``, ``q_1``,
               ``u_knee``), one header line, values in ``%.17g`` (round-trips float64 exactly)
metrics.json   :meth:`Metrics.as_dict` of the run, or ``{"error": ...}`` if the metrics cannot
               be computed (e.g. NaN in a diverged run)
scenario.json  the scenario definition
parameters.json  every parameter used (leg, hydraulics, interface, controller gains)
meta.json      file format, controller, backend, software versions, and the run's ``meta``
============== ==============================================================================

``meta.json`` is the folder's format marker (``"format": "exodyn-simulation-result"``). With
``force`` a save replaces only a folder that exodyn wrote: one with that marker whose every
entry is a file exodyn writes there (:data:`RESULT_LAYOUT`); anything else is refused with the
names of the entries it does not recognise, so that ``--force`` never deletes a user's files.
A save runs with SIGINT and SIGTERM held (:func:`sim.runtime.shutdown.deferred_signals`): it finishes,
then the signal acts, so an interruption never leaves a hidden ``.partial-*`` folder behind.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import uuid
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from exodyn.errors import ExodynError, ParameterError, ShapeError
from exodyn.family import STANCE, PlantFamily, result_family
from sim.results.folders import FolderLayout, OutputFolderError, check_can_write, publish_folder
from sim.results.metrics import Metrics, compute_metrics
from sim.runtime.shutdown import deferred_signals

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "PLOT_FILE",
    "RESULT_FILES",
    "RESULT_FORMAT",
    "RESULT_LAYOUT",
    "STATUSES",
    "FolderLayout",
    "OutputFolderError",
    "SimulationResult",
    "check_can_write",
    "column_names",
    "publish_folder",
    "software_versions",
]

#: Values allowed for ``meta["status"]``.
STATUSES: tuple[str, ...] = ("complete", "diverged", "interrupted", "pull", "slip")

#: Files written by :meth:`SimulationResult.save`.
RESULT_FILES: tuple[str, ...] = (
    "signals.npz",
    "signals.csv",
    "metrics.json",
    "scenario.json",
    "parameters.json",
    "meta.json",
)

#: The contact events of a hybrid plant's run (a list of {time, kind, foot, impact_loss}),
#: written when the run has them (``meta["events"]``).
EVENTS_FILE = "events.json"

#: The file a plot of the run gets inside its folder (``exodyn simulate --out DIR --plot``).
PLOT_FILE = "result.png"

_FORMAT = "exodyn-simulation-result"
#: The ``format`` written in ``meta.json``, the marker of a saved result folder.
RESULT_FORMAT = _FORMAT
_FORMAT_VERSION = 1
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# Keyword names of np.savez, which a signal cannot take.
_RESERVED_NAMES = frozenset({"file", "allow_pickle"})


#: A saved result folder: meta.json (the marker), the other result files, and the plot.
RESULT_LAYOUT = FolderLayout(
    marker="meta.json",
    format=_FORMAT,
    files=frozenset(RESULT_FILES) | {PLOT_FILE, EVENTS_FILE},
)


def software_versions() -> dict[str, str]:
    """Versions of exodyn, NumPy and Python (exodyn: ``"unknown"`` when not installed)."""
    try:
        exodyn_version = metadata.version("exodyn")
    except metadata.PackageNotFoundError:
        exodyn_version = "unknown"
    return {
        "exodyn": exodyn_version,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def column_names(name: str, shape: tuple[int, ...], family: PlantFamily | None = None) -> list[str]:
    """CSV column names of signal ``name`` with array shape ``shape`` (sample axis first).

    A vector gives ``[name]``; a multi-column signal whose schema entry (``family``'s, the
    stance leg's by default) names its columns gives named components (``F_hm_x``, ``x_e_z``,
    ``u_knee``, ``P1_hip``); any other gives 1-based indices (``q_1``, ``q_2``, ``q_3``;
    ``a_1_2`` for a 3-D array). A 0-column signal gives none.
    """
    component_shape = tuple(shape[1:])
    if not component_shape:
        return [name]
    spec = (STANCE if family is None else family).signal(name)
    suffixes = spec.columns if spec is not None and spec.columns else None
    if suffixes is not None and component_shape == (len(suffixes),):
        return [f"{name}_{s}" for s in suffixes]
    return [name + "".join(f"_{i + 1}" for i in index) for index in np.ndindex(*component_shape)]


def _json_compatible(value: Any, where: str) -> Any:
    """Return ``value`` as plain JSON types (dict with str keys, list, str, int, float, bool,
    None), converting tuples and NumPy scalars and arrays; raise naming the offending entry."""
    if isinstance(value, np.generic):  # before float: np.float64 subclasses float
        return _json_compatible(value.item(), where)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.ndarray):
        return _json_compatible(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [_json_compatible(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        out = {}
        for key, v in value.items():
            if not isinstance(key, str):
                raise ParameterError(
                    f"{where} must have string keys to be saved as JSON, got key {key!r}"
                )
            out[key] = _json_compatible(v, f"{where}[{key!r}]")
        return out
    raise ParameterError(
        f"{where} must be JSON-serialisable (dict, list, str, number, bool, None), "
        f"got {type(value).__name__} {value!r}"
    )


@dataclass(frozen=True, eq=False, kw_only=True)
class SimulationResult:
    """Logged time series of one run and the inputs that produced them.

    Attributes:
        signals: Time series logged once per control period, first axis = sample index N.
            Must include ``t`` (N,) s, strictly increasing; and ``F_hm`` (N, 2) N, ``u``
            (N, 2) V, ``x_h`` (N, 2) m, ``x_e`` (N, 3) [m, m, rad]. Any other name is accepted
            (e.g. ``q`` (N, 3) rad, ``P1`` (N, 2) Pa, ``theta_q`` (N, 0)); names must be
            identifiers, values numeric (bool, int or float) with N samples. Values may hold
            NaN (a diverged run); the arrays are stored as given, not copied.
        scenario: The scenario definition used (JSON-compatible).
        parameters: Every parameter used: leg, hydraulics, interface, controller gains
            (JSON-compatible).
        controller: Controller set, e.g. ``"farc-c2-l1"``.
        backend: Simulation backend, e.g. ``"python"`` or ``"native"``.
        meta: Run information: e.g. ``status`` (one of :data:`STATUSES`), ``message``,
            ``wall_time`` (s), package versions (JSON-compatible).

    ``scenario``, ``parameters`` and ``meta`` are stored as plain JSON-compatible copies
    (tuples become lists, NumPy scalars and arrays become Python numbers and lists), so that
    :meth:`load` gives back dicts equal to the stored ones.
    """

    signals: dict[str, np.ndarray]
    scenario: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    controller: str
    backend: str
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        scenario = self.scenario if isinstance(self.scenario, Mapping) else {}
        family = result_family(scenario)
        object.__setattr__(self, "signals", self._checked_signals(self.signals, family))
        for name in ("controller", "backend"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise ParameterError(f"{name} must be a str, got {value!r}")
        for name in ("scenario", "parameters", "meta"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise ParameterError(f"{name} must be a dict, got {type(value).__name__}")
            object.__setattr__(self, name, _json_compatible(value, name))
        status = self.meta.get("status", "complete")
        if status not in STATUSES:
            raise ParameterError(f"meta['status'] must be one of {STATUSES}, got {status!r}")

    @staticmethod
    def _checked_signals(signals: object, family: PlantFamily) -> dict[str, np.ndarray]:
        if not isinstance(signals, Mapping):
            raise ParameterError(
                f"signals must be a dict of name -> array, got {type(signals).__name__}"
            )
        required = family.required
        missing = [name for name in required if name not in signals]
        if missing:
            raise ParameterError(f"signals must include {list(required)}; missing {missing}")
        t = np.asarray(signals["t"])
        if t.ndim != 1 or t.size < 1:
            raise ShapeError(f"signal 't' must have shape (N,) with N >= 1, got {t.shape}")
        n = t.size
        checked: dict[str, np.ndarray] = {}
        columns: dict[str, str] = {}
        for name, value in signals.items():
            if not isinstance(name, str) or not _NAME.fullmatch(name):
                raise ParameterError(
                    f"signal names must be identifiers (letters, digits, _), got {name!r}"
                )
            if name in _RESERVED_NAMES:
                raise ParameterError(f"signal name {name!r} is reserved; rename the signal")
            arr = np.asarray(value)
            if arr.dtype.kind not in "biuf":
                raise ParameterError(
                    f"signal {name!r} must be numeric (bool, int or float), got dtype {arr.dtype}"
                )
            if arr.ndim < 1 or arr.shape[0] != n:
                raise ShapeError(
                    f"signal {name!r} must have {n} samples (the length of t) on its first "
                    f"axis, got shape {arr.shape}"
                )
            for column in column_names(name, arr.shape, family):
                if column in columns:
                    raise ParameterError(
                        f"signals {columns[column]!r} and {name!r} both give the CSV column "
                        f"{column!r}; rename one of them"
                    )
                columns[column] = name
            checked[name] = arr
        if np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("signal 't' must be finite and strictly increasing")
        return checked

    # -----------------------------------------------------------------------------------------
    # Access and derived quantities
    # -----------------------------------------------------------------------------------------

    def __getitem__(self, name: str) -> np.ndarray:
        """The logged signal ``name``, e.g. ``result["F_hm"]`` (N, 2) N."""
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(
                f"no signal {name!r} in this result; available: {sorted(self.signals)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    @property
    def time(self) -> np.ndarray:
        """Sample times ``t``, shape (N,), s."""
        return self.signals["t"]

    @property
    def duration(self) -> float:
        """Simulated duration :math:`T = t_{N-1} - t_0`, s."""
        t = self.signals["t"]
        return float(t[-1] - t[0])

    @property
    def family(self) -> PlantFamily:
        """The run's plant family (``scenario["family"]``, default the stance leg)."""
        return result_family(self.scenario)

    @property
    def status(self) -> str:
        """``meta["status"]``: "complete", "diverged" or "interrupted" (default "complete")."""
        return self.meta.get("status", "complete")

    def metrics(self, *, valve_limit: float | None = None) -> Metrics | Any:
        """Performance indexes of the run: the family's metrics (:attr:`PlantFamily.metrics`),
        for the stance leg the paper's Tables 1-4 (:func:`compute_metrics`).

        Args:
            valve_limit: Valve saturation limit, V; by default the limit the run recorded in
                ``meta["valve_limit"]``, else saturation is read from the difference between
                ``u_cmd`` and ``u``.
        """
        if valve_limit is None:
            recorded = self.meta.get("valve_limit")
            if isinstance(recorded, int | float) and not isinstance(recorded, bool):
                valve_limit = float(recorded)
        family = self.family
        if family.metrics is not None:
            extra = {"events": self.meta["events"]} if "events" in self.meta else {}
            return family.metrics(
                self.signals,
                valve_limit=valve_limit,
                parameters=self.parameters,
                status=self.status,
                **extra,
            )
        hyd = self.parameters.get("plant", {}).get("hydraulics", {})
        tank = hyd.get("tank_pressure") if isinstance(hyd, dict) else None
        return compute_metrics(self.signals, valve_limit=valve_limit, tank_pressure=tank)

    def plot(self, path: str | os.PathLike[str] | None = None, *, show: bool = False) -> Figure:
        """Plot the run (see :func:`sim.results.plotting.plot_result`); save a PNG when ``path`` given."""
        from sim.results.plotting import plot_result

        return plot_result(self, path, show=show)

    # -----------------------------------------------------------------------------------------
    # Files
    # -----------------------------------------------------------------------------------------

    def save(self, folder: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write the result into ``folder`` (see the module docstring for the files).

        The files are written into a hidden temporary folder next to ``folder`` and renamed
        into place at the end, so a failed save leaves either no folder or the previous one,
        never a half-written one. SIGINT and SIGTERM are held until the save has finished.

        Args:
            folder: Destination folder; its parent is created if needed.
            force: Replace an existing non-empty ``folder``. Only a folder that exodyn wrote
                (:data:`RESULT_LAYOUT`: the ``meta.json`` marker and nothing but the files a
                save and ``--plot`` write) is replaced; anything else is refused even with
                ``force``, naming the entries not recognised, so that no user file is deleted.

        Returns:
            The destination folder.

        Raises:
            OutputFolderError: (a :class:`FileExistsError`) ``folder`` is a file; it exists,
                is not empty and ``force`` is False; it holds entries exodyn did not write; or
                another process saved to it at the same time and finished first.
        """
        folder = Path(folder)
        what = "the result"
        hint = "" if force else "pass force=True (--force on the command line)"
        with deferred_signals():
            existing = RESULT_LAYOUT.check_replaceable(folder, what, hint)
            folder.parent.mkdir(parents=True, exist_ok=True)
            partial = folder.parent / f".{folder.name}.partial-{uuid.uuid4().hex[:12]}"
            partial.mkdir()
            try:
                self._write_files(partial)
            except BaseException:
                shutil.rmtree(partial, ignore_errors=True)
                raise
            publish_folder(partial, folder, existing, what)
        return folder

    def _write_files(self, folder: Path) -> None:
        np.savez_compressed(folder / "signals.npz", **self.signals)
        self._write_csv(folder / "signals.csv")
        try:
            metrics: dict[str, Any] = self.metrics().as_dict()
        except ExodynError as exc:
            metrics = {"error": f"metrics not available: {exc}"}
        _write_json(folder / "metrics.json", metrics)
        _write_json(folder / "scenario.json", self.scenario)
        _write_json(folder / "parameters.json", self.parameters)
        if "events" in self.meta:
            _write_json(folder / "events.json", self.meta["events"])
        _write_json(
            folder / "meta.json",
            {
                "format": _FORMAT,
                "format_version": _FORMAT_VERSION,
                "controller": self.controller,
                "backend": self.backend,
                "saved_with": software_versions(),
                "meta": self.meta,
            },
        )

    def _write_csv(self, path: Path) -> None:
        """Write signals.csv: ``t`` first, one column per scalar component, ``%.17g``."""
        names = ["t", *(name for name in self.signals if name != "t")]
        n = self.signals["t"].shape[0]
        family = self.family
        header: list[str] = []
        blocks: list[np.ndarray] = []
        for name in names:
            arr = self.signals[name]
            header.extend(column_names(name, arr.shape, family))
            blocks.append(arr.reshape(n, -1).astype(float))
        np.savetxt(
            path,
            np.hstack(blocks),
            fmt="%.17g",
            delimiter=",",
            header=",".join(header),
            comments="",
        )

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> SimulationResult:
        """Load a result written by :meth:`save`, exactly as it was saved.

        Reads ``signals.npz``, ``scenario.json``, ``parameters.json`` and ``meta.json``; the
        CSV and the metrics are derived data and are not read.

        Raises:
            FileNotFoundError: ``folder`` or one of the files above does not exist.
            ParameterError: A file is corrupt or not of this format.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(
                f"no saved simulation result at {folder}: "
                + ("it is not a folder" if folder.exists() else "the folder does not exist")
            )
        for name in ("signals.npz", "scenario.json", "parameters.json", "meta.json"):
            if not (folder / name).is_file():
                raise FileNotFoundError(
                    f"{folder} is not a complete saved simulation result: {name} is missing"
                )
        header = _read_json(folder / "meta.json")
        if not isinstance(header, dict) or header.get("format") != _FORMAT:
            raise ParameterError(
                f"{folder / 'meta.json'} is not the meta file of a saved simulation result "
                f"(expected 'format': {_FORMAT!r})"
            )
        if header.get("format_version") != _FORMAT_VERSION:
            raise ParameterError(
                f"{folder / 'meta.json'} has format_version {header.get('format_version')!r}; "
                f"this version of exodyn reads format_version {_FORMAT_VERSION}"
            )
        signals = _read_signals(folder / "signals.npz")
        try:
            return cls(
                signals=signals,
                scenario=_read_json(folder / "scenario.json"),
                parameters=_read_json(folder / "parameters.json"),
                controller=header.get("controller"),
                backend=header.get("backend"),
                meta=header.get("meta"),
            )
        except ExodynError as exc:
            raise type(exc)(f"{folder} holds an invalid simulation result: {exc}") from exc


def _corrupt(path: Path, reason: str) -> ParameterError:
    """The error of a damaged result file (the same for every kind of damage)."""
    return ParameterError(f"{path} is corrupt or not a NumPy .npz archive: {reason}")


def _read_signals(path: Path) -> dict[str, np.ndarray]:
    """The arrays of ``signals.npz``; any damage (not a zip archive, a truncated or altered
    member, damaged compressed data, a member that is not a plain array) is a
    :class:`ParameterError` saying the file is corrupt. Pickled data is never loaded."""
    with path.open("rb") as fh:
        head = fh.read(4)
    if head not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise _corrupt(path, "it is not a zip archive")
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {name: archive[name] for name in archive.files}
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise _corrupt(path, f"damaged data ({type(exc).__name__}: {exc})") from exc
    except ValueError as exc:  # e.g. a member holding pickled objects: not a result's array
        raise _corrupt(path, f"a member is not a plain numeric array ({exc})") from exc


def _write_json(path: Path, value: Any) -> None:
    """Write ``value`` as indented UTF-8 JSON (floats as repr, so they read back exactly)."""
    path.write_text(json.dumps(value, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{path} is corrupt: not valid JSON ({exc})") from exc
