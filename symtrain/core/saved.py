"""The house pattern of a result past simulation (route plan, horizon problem, rig): a result
says its ``summary()`` (SI, JSON-ready) and ``report()`` (text), draws itself
(``plot(path)``), ``save(folder)`` s atomically and loads back (``load(folder)``).  The
folder always holds ``summary.json`` (the result's scalars, the problem's figures and the
summary) and the figure; each result adds its own files (:meth:`SavedResult._files`)."""
from __future__ import annotations

import json
from pathlib import Path

from symtrain.core.files import plain, replaced_folder


class SavedResult:
    FIGURE = "result.png"
    SCALARS: tuple = ()        # the result's scalar fields, kept in summary.json
    ARRAYS: tuple = ()         # its array fields, kept in trajectory.npz (those that are not None)

    def __repr__(self) -> str:
        """One line: the class and the first line of its report (the arrays are not text;
        the subclasses are ``@dataclass(repr=False)``, so this one is kept)."""
        return f"{type(self).__name__}({self.report().splitlines()[0][:200]})"

    def _files(self, tmp: Path) -> None:
        """Write the result's own files into the temporary folder ``tmp``: by default its
        :attr:`ARRAYS` as ``trajectory.npz``."""
        import numpy as np
        np.savez_compressed(tmp / "trajectory.npz", **{k: getattr(self, k) for k in self.ARRAYS
                                                        if getattr(self, k) is not None})

    @classmethod
    def _saved_arrays(cls, arrays: dict) -> dict:
        """The :attr:`ARRAYS` of a loaded trajectory.npz by name (None where not saved)."""
        return {k: arrays.get(k) for k in cls.ARRAYS}

    def _record(self) -> dict:
        """What summary.json keeps beside the summary (with the arrays, enough for ``load``)."""
        return {k: getattr(self, k) for k in self.SCALARS}

    def save(self, folder) -> Path:
        """Write the result folder atomically; a folder symtrain did not write is refused
        (:class:`~symtrain.core.files.NotOurs`)."""
        folder = Path(folder)
        with replaced_folder(folder) as tmp:
            self._files(tmp)
            (tmp / "summary.json").write_text(json.dumps(plain({**self._record(), "summary": self.summary()}),
                                                         indent=1))
            self.plot(tmp / self.FIGURE)
        return folder

    @classmethod
    def load(cls, folder):
        """A result written by :meth:`save`, back (:meth:`_from_saved` per class)."""
        import numpy as np
        folder = Path(folder)
        rec = json.loads((folder / "summary.json").read_text())
        with np.load(folder / "trajectory.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        return cls._from_saved(folder, rec, arrays)

    @classmethod
    def _from_saved(cls, folder: Path, rec: dict, arrays: dict):   # pragma: no cover - interface
        """The result from its summary.json record and trajectory.npz arrays."""
        raise NotImplementedError


ENERGIES = ("energy", "energy_traction", "energy_braking")   # a playback's scalars


def run_arrays(arrays: dict, prefix: str) -> dict:
    """A playback saved as ``<prefix><key>`` arrays, its energies as floats."""
    out = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
    for k in ENERGIES:
        if k in out:
            out[k] = float(out[k])
    return out


def labelled(ax, xlabel: str, ylabel: str, title: str | None = None, fontsize: int = 9) -> None:
    """An axes' labels, title, legend and grid, as every result's figure has them."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=fontsize)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def finish_figure(plt, fig, path) -> Path:
    """Lay out, write (110 dpi) and close ``fig``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


__all__ = ["SavedResult", "finish_figure", "labelled", "run_arrays"]
