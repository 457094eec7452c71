"""The result of one composition optimisation (:meth:`Composition.solve
<symtrain.studies.optimise.Composition.solve>`) in the house pattern
(:class:`~symtrain.core.saved.SavedResult`): the problem's objective and manoeuvres, the
method's settings, the search (:class:`~symtrain.studies.gna.GNAResult`) and the consist
before and after.  It says ``summary()`` (SI, JSON-ready) and ``report()`` (the command's
text), draws the search and the arrangement, writes the optimised train file
(:meth:`CompositionResult.train_file`) and saves a folder that loads back."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symtrain.core.saved import SavedResult, finish_figure, labelled
from symtrain.studies.gna import GNAResult

TRAIN_FILE = "train.yaml"     # the optimised train, in the result folder


@dataclass(repr=False)
class CompositionResult(SavedResult):
    """The best arrangement of one train file's vehicles for ``objective`` over
    ``manoeuvres``.  ``before`` / ``after``: consist entries (the train file's YAML) of the
    file's order and of the best; ``mass_before`` / ``mass_after`` [kg] per position;
    forces [N].  Saved as ``summary.json``, ``trajectory.npz`` (the search's history and the
    masses per position), ``train.yaml`` (the optimised train file) and ``optimise.png``."""

    FIGURE = "optimise.png"
    SCALARS = ("objective", "manoeuvres", "settings", "file", "name", "before", "after", "vehicles_before",
               "vehicles_after", "raw", "file_manoeuvre")

    objective: str
    manoeuvres: list            # the manoeuvres' names, in the problem's order
    settings: dict              # the method's (GnaSettings.record())
    search: GNAResult
    file: str                   # the train file, as named
    name: str                   # the train's name
    before: list                # consist entries of the baseline
    after: list                 # ... of the best
    vehicles_before: list       # vehicle names per position
    vehicles_after: list
    mass_before: np.ndarray     # [kg] per position
    mass_after: np.ndarray
    raw: dict                   # the train file's mapping (the optimised file keeps all but its consist)
    file_manoeuvre: bool = False    # the manoeuvre is the train file's own (no standard ones named)

    @property
    def change(self) -> float:
        """Relative change of the fitness, best over baseline minus 1."""
        return self.search.best_fitness / self.search.baseline_fitness - 1

    @staticmethod
    def _locos(consist) -> list:
        return [k for k, e in enumerate(consist) if "role" in e]

    def locomotive_positions(self) -> list:
        """Positions (head = 0) of the locomotives in the best arrangement."""
        return self._locos(self.after)

    def locomotive_places_pct(self) -> list:
        """The same as per cent of the train (head 0, tail 100)."""
        return [100 * k / max(len(self.after) - 1, 1) for k in self.locomotive_positions()]

    def summary(self) -> dict:
        s = self.search
        out = {"objective": self.objective, "manoeuvres": list(self.manoeuvres), "baseline": s.baseline_fitness,
               "best": s.best_fitness, "change": self.change, "iterations": s.iterations,
               "evaluations": s.evaluations, "abandoned": s.abandoned,
               "locomotive_positions": self.locomotive_positions(),
               "locomotive_places_pct": self.locomotive_places_pct(),
               "gna": self.settings, "population_size": s.size, "history": list(s.history),
               "consist": self.after}
        if s.baseline_forces:
            out.update(max_tension_before_N=s.baseline_forces[0], max_compression_before_N=s.baseline_forces[1],
                       max_tension_after_N=s.best_forces[0], max_compression_after_N=s.best_forces[1])
        return out

    def report(self) -> str:
        s = self.search
        locos = self.locomotive_positions()
        over = (f"the file's manoeuvre ({self.manoeuvres[0]})" if self.file_manoeuvre
                else ", ".join(self.manoeuvres))
        text = (f"{self.objective} over {over}: baseline {s.baseline_fitness:.6g}, best "
                f"{s.best_fitness:.6g} ({100 * self.change:+.1f} %) after {s.iterations} iterations, "
                f"{s.evaluations} evaluations ({s.abandoned} dropped before the end of their runs; GNA preset "
                f"{self.settings['preset']}, Z = {s.size})\n"
                "locomotives at " + ", ".join(f"{pct:.0f} %" for pct in self.locomotive_places_pct())
                + " of the train (" + ", ".join(f"{self.vehicles_after[k]}: {self.after[k]['role']}" for k in locos)
                + ")")
        if s.baseline_forces:
            (t0, c0), (t1, c1) = s.baseline_forces, s.best_forces
            text += (f"\nmax tension {t0 / 1e3:.1f} -> {t1 / 1e3:.1f} kN, max compression {c0 / 1e3:.1f} -> "
                     f"{c1 / 1e3:.1f} kN")
        return text

    def train_file(self) -> str:
        """The optimised train file (YAML text): the input file with the best consist (a
        generated train's ``generate`` entry replaced by the consist it drew)."""
        import yaml
        out = dict(self.raw)
        tr = {k: v for k, v in (self.raw.get("train") or {}).items() if k not in ("generate", "consist")}
        out["train"] = {"consist": self.after, **tr}
        return yaml.safe_dump(out, sort_keys=False, allow_unicode=True)

    def plot(self, path):
        """The best fitness per iteration, and the mass per position before and after with
        the locomotives marked."""
        from symtrain.simulation.plots import _pyplot
        plt = _pyplot()
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6))
        h = list(self.search.history)
        a1.plot(range(len(h)), h, "o-", ms=3, label="best so far")
        a1.axhline(self.search.baseline_fitness, color="0.5", lw=0.8, label="the file's order")
        labelled(a1, "iteration (0: the first population)", f"best {self.objective}",
                 f"{self.name}: {self.objective} {100 * self.change:+.1f} % "
                 f"(GNA preset {self.settings['preset']}, Z = {self.search.size})")
        k = np.arange(len(self.mass_before))
        a2.step(k, self.mass_before / 1e3, where="mid", label="file's order", color="0.5")
        a2.step(k, self.mass_after / 1e3, where="mid", label="best", color="C0")
        for j in self._locos(self.after):
            a2.axvline(j, color="C3", lw=0.8)
        labelled(a2, "position (head = 0); red: locomotives in the best order", "vehicle mass [t]")
        return finish_figure(plt, fig, path)

    def _record(self) -> dict:
        s = self.search
        return {**super()._record(), "search": {
            "best": [int(i) for i in s.best], "best_fitness": s.best_fitness, "baseline_fitness": s.baseline_fitness,
            "evaluations": s.evaluations, "iterations": s.iterations, "abandoned": s.abandoned, "size": s.size,
            "baseline_forces": list(s.baseline_forces), "best_forces": list(s.best_forces)}}

    def _files(self, tmp) -> None:
        (tmp / TRAIN_FILE).write_text(self.train_file())
        np.savez_compressed(tmp / "trajectory.npz", history=np.asarray(self.search.history, dtype=float),
                            mass_before=self.mass_before, mass_after=self.mass_after)

    @classmethod
    def _from_saved(cls, folder, rec: dict, a: dict) -> "CompositionResult":
        g = dict(rec["search"])
        g.update(baseline_forces=tuple(g["baseline_forces"]), best_forces=tuple(g["best_forces"]),
                 history=[float(x) for x in a["history"]])
        return cls(search=GNAResult(**g), mass_before=a["mass_before"], mass_after=a["mass_after"],
                   **{k: rec[k] for k in cls.SCALARS})


__all__ = ["CompositionResult", "TRAIN_FILE"]
