"""The report of an EOM check: each function's blocks, their worst component and the mistakes recognised.

A :class:`FunctionResult` per function of the student's file, of :class:`BlockResult` per
block of its output (e.g. ``p_ddot``), each with its :class:`Worst` component and case and the
mistakes that reproduce it (:mod:`nrotor_core.exercises.diagnosis`); :class:`EomReport` holds
them all, as printable lines and as a dict.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import escape_text
from .diagnosis import Mistake

#: relative tolerance of the check (of each component, relative to the size of its equation's terms)
RTOL = 1e-9


@dataclass(frozen=True)
class Worst:
    """The component and case where a block disagrees most (``index``: the case's place in the check's cases)."""

    component: str
    index: int
    vehicle: str
    family: str
    inputs: str
    expected: float
    got: float
    error: float

    def describe(self) -> str:
        return (f"worst {self.component}: expected {self.expected:.10g}, got {self.got:.10g} (relative error "
                f"{self.error:.3g}) on vehicle {self.vehicle} ({self.family}) at {self.inputs}")  # fmt: skip


@dataclass(frozen=True)
class BlockResult:
    """One block of a function's output (e.g. ``p_ddot``) compared with the reference.

    Attributes
    ----------
    name : str
        ``p_dot``, ``p_ddot``, ``psi_dot``, ``psi_ddot``, ``tau``, ``omega_dot``, ``R``, ...
    equation : str
        Where the script defines it.
    passed : bool
    max_error : float
        Largest relative error over all cases and components.
    worst : Worst or None
        Where it is largest (None when it passed).
    mistakes : tuple of tuple of Mistake
        Each entry a set of mistakes that reproduces the block exactly (usually one entry).
    failing : dict
        ``{"families": [...], "vehicles": [...]}`` where it fails (empty when it passed).
    hints : tuple of str
        When no mistake is recognised: what the pattern of failing cases points at.
    """

    name: str
    equation: str
    passed: bool
    max_error: float
    worst: Worst | None = None
    mistakes: tuple = ()
    failing: dict = field(default_factory=dict)
    hints: tuple = ()

    @property
    def recognised(self) -> bool:
        return bool(self.mistakes)

    def lines(self) -> list[str]:
        if self.passed:
            return [f"  {self.name} ({self.equation}): ok (largest relative error {self.max_error:.2g})"]
        out = [f"  {self.name} ({self.equation}): WRONG, {self.worst.describe()}"]
        if len(self.mistakes) == 1:
            out += [f"    mistake: {m.text}" for m in self.mistakes[0]]
        elif self.mistakes:
            out.append("    it matches any of these mistakes:")
            out += ["    - " + "; and ".join(m.text for m in combo) for combo in self.mistakes]
        else:
            out.append(f"    fails on: {', '.join(self.failing.get('families', []))} states; vehicles: "
                       f"{', '.join(self.failing.get('vehicles', []))} (no common mistake reproduces it)")  # fmt: skip
            out += [f"    hint: {h}" for h in self.hints]
        return out

    def to_dict(self) -> dict:
        return {
            "name": self.name, "equation": self.equation, "passed": self.passed, "max_error": self.max_error,
            "worst": None if self.worst is None else dict(vars(self.worst)),
            "mistakes": [[{"key": m.key, "piece": m.piece, "text": m.text} for m in combo] for combo in self.mistakes],
            "failing": self.failing, "hints": list(self.hints),
        }  # fmt: skip


@dataclass(frozen=True)
class FunctionResult:
    """One function of the student's file: ``error`` if a call failed, else its blocks."""

    name: str
    passed: bool
    blocks: tuple = ()
    error: str | None = None

    def lines(self) -> list[str]:
        if self.error:
            return [f"{self.name}: FAILED: {self.error}"]
        out = [f"{self.name}: {'ok' if self.passed else 'WRONG'}"]
        for b in self.blocks:
            out += b.lines()
        return out

    def to_dict(self) -> dict:
        return {"name": self.name, "passed": self.passed, "error": self.error,
                "blocks": [b.to_dict() for b in self.blocks]}  # fmt: skip


@dataclass(frozen=True)
class EomReport:
    """The result of :func:`~.eom_check.check_eom`.

    Attributes
    ----------
    source : str
        The file checked.
    passed : bool
        The file loaded and every function it defines agrees with the reference.
    functions : tuple of FunctionResult
        One per function checked, in the order of the table of :mod:`.eom_check`.
    n_cases : int
        States and thrust sets compared.
    vehicles : tuple of (name, description)
    tolerance : float
    error : str or None
        Why nothing could be checked (the file does not load, or defines none of the functions).
    """

    source: str
    passed: bool
    functions: tuple = ()
    n_cases: int = 0
    vehicles: tuple = ()
    tolerance: float = RTOL
    error: str | None = None

    @property
    def mistakes(self) -> list[Mistake]:
        """Every mistake recognised, in every function and block (each once)."""
        seen = {}
        for f in self.functions:
            for b in f.blocks:
                for combo in b.mistakes[:1]:
                    for m in combo:
                        seen.setdefault(m.key, m)
        return list(seen.values())

    def function(self, name: str) -> FunctionResult:
        return next(f for f in self.functions if f.name == name)

    def lines(self) -> list[str]:
        """The report as printable lines (every one escaped: the file's text cannot add lines)."""
        head = f"EOM check of {self.source}: {'PASSED' if self.passed else 'FAILED'}"
        if self.error:
            return [escape_text(head), escape_text(self.error)]
        out = [f"{head} ({self.n_cases} states and thrust sets on {len(self.vehicles)} vehicles: "
               f"{', '.join(n for n, _ in self.vehicles)}; tolerance {self.tolerance:g} relative)"]  # fmt: skip
        for f in self.functions:
            out += f.lines()
        return [escape_text(line) for line in out]

    def text(self) -> str:
        return "\n".join(self.lines())

    def to_dict(self) -> dict:
        return {"source": self.source, "passed": self.passed, "n_cases": self.n_cases, "tolerance": self.tolerance,
                "vehicles": [{"name": n, "description": d} for n, d in self.vehicles], "error": self.error,
                "functions": [f.to_dict() for f in self.functions]}  # fmt: skip


__all__ = ["RTOL", "BlockResult", "EomReport", "FunctionResult", "Worst"]
