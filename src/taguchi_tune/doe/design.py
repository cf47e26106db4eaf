"""Experiment designs: an inner orthogonal array of controllable factors crossed with noise.

This is the layout of the paper's Section 2 and Table 3: the controllable factors (the gains)
vary along the rows of an orthogonal array (the inner array), and every row is run at every
condition of the noise factors (the outer array: the feedrate levels f_L, f_M, f_H), possibly
replicated. Several noise factors are crossed in full (a full factorial outer array) or
compounded into one noise factor whose condition j sets every noise factor to its level j
(Taguchi's compound noise, Phadke 1989, Section 6.3).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from taguchi_tune.doe.selection import ArrayAssignment, select_array
from taguchi_tune.io.values import LevelValue, Name

if TYPE_CHECKING:  # pandas is imported when a table is asked for: it slows the CLI's start
    import pandas as pd

__all__ = [
    "Factor",
    "NoiseFactor",
    "Design",
    "DesignSpec",
    "build_design",
    "design_from_spec",
]

Level = float | int | str


@dataclass(frozen=True)
class Factor:
    """A controllable factor and the physical value of each of its levels (level 1 first)."""

    name: str
    levels: tuple[Level, ...]

    @property
    def n_levels(self) -> int:
        """Number of levels."""
        return len(self.levels)


@dataclass(frozen=True)
class NoiseFactor:
    """A noise factor (e.g. the feedrate) and its levels."""

    name: str
    levels: tuple[Level, ...]


@dataclass(frozen=True)
class Design:
    """An inner array of controllable factors crossed with an outer set of noise conditions.

    Attributes
    ----------
    factors
        The controllable factors in column order.
    assignment
        The orthogonal array and the column of each factor.
    noise
        The noise factors.
    noise_conditions
        One mapping noise factor -> level index (0-based) per outer condition.
    replicates
        Repetitions of each (row, noise condition) cell.
    """

    factors: tuple[Factor, ...]
    assignment: ArrayAssignment
    noise: tuple[NoiseFactor, ...] = ()
    noise_conditions: tuple[dict[str, int], ...] = field(default_factory=lambda: ({},))
    replicates: int = 1

    @property
    def inner_runs(self) -> int:
        """Rows of the inner array."""
        return self.assignment.runs

    @property
    def level_codes(self) -> dict[str, np.ndarray]:
        """Level code (1..k) of each factor in each inner run."""
        return self.assignment.design_matrix()

    def response_columns(self) -> list[str]:
        """Names of the response columns of the wide table, one per noise condition x replicate.

        With one noise factor they are named after its levels (``y_f500``: factor ``f``, level
        500), as in the paper's Table 3 (y(f_L), y(f_M), y(f_H)); otherwise ``y_n1``, ``y_n2``
        ...; replicates add ``_r1``, ``_r2``.
        """
        names = []
        for j, cond in enumerate(self.noise_conditions, start=1):
            if not self.noise:
                base = "y"
            elif len(self.noise) == 1:
                nf = self.noise[0]
                base = f"y_{nf.name}{nf.levels[cond[nf.name]]}"
            else:
                base = f"y_n{j}"
            if self.replicates == 1:
                names.append(base if base != "y" else "y1")
            else:
                names.extend(f"{base}_r{r}" for r in range(1, self.replicates + 1))
        return names

    def wide_table(self) -> pd.DataFrame:
        """The analysis table: one row per inner run, factor values, empty response columns.

        Filled in, it is exactly what ``taguchi-tune analyze`` reads.
        """
        codes = self.level_codes
        data: dict[str, object] = {"run": np.arange(1, self.inner_runs + 1)}
        for f in self.factors:
            data[f.name] = [f.levels[c - 1] for c in codes[f.name]]
        import pandas as pd

        frame = pd.DataFrame(data)
        for name in self.response_columns():
            frame[name] = np.nan
        return frame

    def run_sheet(self, randomize: bool = False, seed: int | None = None) -> pd.DataFrame:
        """The run sheet: one line per experiment with physical values, in execution order.

        Parameters
        ----------
        randomize
            Shuffle the execution order (a seeded permutation), so that drifts of the rig do
            not alias with a factor.
        seed
            Seed of the permutation (``numpy.random.default_rng``).
        """
        codes = self.level_codes
        rows = []
        for i in range(self.inner_runs):
            for j, cond in enumerate(self.noise_conditions, start=1):
                for r in range(1, self.replicates + 1):
                    row: dict[str, object] = {"inner_run": i + 1, "noise_condition": j,
                                              "replicate": r}
                    for f in self.factors:
                        row[f.name] = f.levels[codes[f.name][i] - 1]
                    for nf in self.noise:
                        row[nf.name] = nf.levels[cond[nf.name]]
                    row["y"] = None
                    rows.append(row)
        import pandas as pd

        sheet = pd.DataFrame(rows)
        if randomize:
            order = np.random.default_rng(seed).permutation(len(sheet))
            sheet = sheet.iloc[order].reset_index(drop=True)
        sheet.insert(0, "run", np.arange(1, len(sheet) + 1))
        return sheet


# --- the design file (TOML) -------------------------------------------------------------------


class _FactorSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    levels: list[LevelValue] = Field(min_length=2, max_length=5)

    @field_validator("levels")
    @classmethod
    def _distinct(cls, v: list[Level]) -> list[Level]:
        if len(set(map(str, v))) != len(v):
            raise ValueError("levels must be distinct")
        return v


class _NoiseSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")
    levels: list[LevelValue] = Field(min_length=1)


class _DesignOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")
    array: str = "auto"
    replicates: int = Field(default=1, ge=1, le=100)
    noise: Literal["full", "compound"] = "full"
    randomize: bool = False
    seed: int | None = None
    interactions: list[tuple[str, str]] = Field(default_factory=list)


class DesignSpec(BaseModel):
    """The design file: ``[factors.NAME] levels = [...]``, ``[noise.NAME]``, ``[design]``."""

    model_config = ConfigDict(extra="forbid")
    name: Name = "design"
    factors: dict[Name, _FactorSpec] = Field(min_length=1)
    noise: dict[Name, _NoiseSpec] = Field(default_factory=dict)
    design: _DesignOptions = Field(default_factory=_DesignOptions)

    @model_validator(mode="after")
    def _check(self) -> DesignSpec:
        if self.design.noise == "compound" and self.noise:
            counts = {len(n.levels) for n in self.noise.values()}
            if len(counts) != 1:
                raise ValueError("compound noise needs every noise factor to have as many levels")
        for a, b in self.design.interactions:
            for name in (a, b):
                if name not in self.factors:
                    raise ValueError(f"interaction names unknown factor {name!r}")
        return self


def _noise_conditions(noise: Sequence[NoiseFactor], compound: bool) -> tuple[dict[str, int], ...]:
    if not noise:
        return ({},)
    if compound:
        k = len(noise[0].levels)
        return tuple({nf.name: j for nf in noise} for j in range(k))
    grids = itertools.product(*(range(len(nf.levels)) for nf in noise))
    return tuple({nf.name: j for nf, j in zip(noise, combo, strict=True)} for combo in grids)


def build_design(
    factors: Sequence[Factor],
    noise: Sequence[NoiseFactor] = (),
    *,
    array: str = "auto",
    replicates: int = 1,
    compound_noise: bool = False,
    interactions: Sequence[tuple[str, str]] = (),
) -> Design:
    """Assemble a crossed design (inner orthogonal array x outer noise conditions).

    Parameters
    ----------
    factors
        Controllable factors with their physical level values.
    noise
        Noise factors; crossed in full unless ``compound_noise``.
    array
        ``"auto"`` picks the smallest standard array that holds the factors (see
        :func:`~taguchi_tune.doe.selection.select_array`); a name such as ``"L9"`` forces one.
    replicates
        Repetitions of every cell.
    compound_noise
        Compound the noise factors into one factor (condition j = every noise factor at level j).
    interactions
        Pairs of factors whose interaction columns must be kept clear.
    """
    levels = {f.name: f.n_levels for f in factors}
    assignment = select_array(levels, interactions, array=None if array == "auto" else array)
    return Design(
        factors=tuple(factors),
        assignment=assignment,
        noise=tuple(noise),
        noise_conditions=_noise_conditions(noise, compound_noise),
        replicates=replicates,
    )


def design_from_spec(spec: DesignSpec) -> Design:
    """Build the :class:`Design` a validated design file describes."""
    return build_design(
        [Factor(name, tuple(f.levels)) for name, f in spec.factors.items()],
        [NoiseFactor(name, tuple(n.levels)) for name, n in spec.noise.items()],
        array=spec.design.array,
        replicates=spec.design.replicates,
        compound_noise=spec.design.noise == "compound",
        interactions=spec.design.interactions,
    )


def level_values(design: Design) -> Mapping[str, tuple[Level, ...]]:
    """Physical values of every factor's levels, for the analysis's interpolation."""
    return {f.name: f.levels for f in design.factors}
