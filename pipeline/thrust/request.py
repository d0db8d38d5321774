"""What ``reconflab thrust`` is told about its input besides the fit settings.

Imports nothing heavy: the command line reads :data:`KINDS` when it is built.
"""

from __future__ import annotations

from dataclasses import dataclass

#: what an input can be (``auto``: told by :func:`pipeline.thrust.reading.read_input`)
KINDS = ("auto", "filtered", "loadcell", "log", "table", "stand")


@dataclass(frozen=True)
class FileRequest:
    """The input's description (each None: from the file, else the default).

    Attributes:
        kind: what the input is (:data:`KINDS`; ``"auto"``: guessed).
        pwm_column, force_column: the command and force columns.
        force_unit: the force column's unit (None: as its name states).
        time_column: time column of a log, s.
        sample_rate_hz: a log without a time column: its rate, Hz.
        command_unit, command_full_scale: the command's unit (and largest count).
        cells: a raw log's cell columns (None: cell_1, cell_2, ...).
        cell_scale, cell_offset: raw ADC cells: N per count and zero in counts, one value or
            one per cell (empty: the cells are in a force unit).
        cutoff_hz, order: the raw log's Butterworth low-pass, Hz.
        mean_window: the moving mean in samples (the old spelling) or ``mean_window_s`` in
            s (None both: 2.5 s).
        neutral: the neutral command (None: the table's metadata, else the unit's default).
        vehicle: the vehicle name recorded in the fit.
        vehicle_mass_kg: its mass, kg, for the plausibility check (None: not checked).
    """

    kind: str = "auto"
    pwm_column: str | None = None
    force_column: str | None = None
    force_unit: str | None = None
    time_column: str = "t"
    sample_rate_hz: float | None = None
    command_unit: str | None = None
    command_full_scale: float | None = None
    cells: tuple[str, ...] | None = None
    cell_scale: tuple[float, ...] = ()
    cell_offset: tuple[float, ...] = ()
    cutoff_hz: float = 2.0
    order: int = 6
    mean_window: int | None = None
    mean_window_s: float | None = None
    neutral: float | None = None
    vehicle: str | None = None
    vehicle_mass_kg: float | None = None
