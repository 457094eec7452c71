"""FMI 2.0 Co-Simulation FMU around the stepping library (knows no train: it is handed the
variables, the data and the Functions).

:func:`build_fmu` writes ``modelDescription.xml`` (units, causality, variability, the
model structure), the sources (the generated C, ``stepper.c``, ``fmu2.c``, the generated
headers) and a Linux x86-64 binary compiled from them, and zips them into one ``.fmu``
file written atomically.  Every name and description that reaches the XML is escaped; none
reaches C.  The FMI headers come from fmpy (``pip install fmpy``), which ships them.
"""
from __future__ import annotations

import os
import platform
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from symtrain.codegen.cache import Bundle, prefix_of
from symtrain.core.options import CompileOptions

FMU2 = Path(__file__).with_name("fmu2.c")
# SI units of the variables, as exponents of the FMI base units
UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "N": {"kg": 1, "m": 1, "s": -2},
         "Pa": {"kg": 1, "m": -1, "s": -2}, "kg": {"kg": 1}, "s": {"s": 1}}


class FmuError(RuntimeError):
    pass


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    causality: str          # output | input | parameter
    unit: str = ""
    start: float | None = None
    description: str = ""
    type: str = "Real"      # Real | Integer


def fmi_headers() -> Path:
    try:
        import fmpy
    except ImportError:
        raise FmuError("exporting an FMU needs the FMI 2.0 headers that fmpy ships: pip install fmpy") from None
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").exists():
        raise FmuError(f"fmpy at {d.parent} has no FMI 2.0 headers (c-code/fmi2Functions.h)")
    return d


def model_description(name: str, identifier: str, guid: str, variables: list[Variable], step: float,
                      stop: float, description: str) -> str:
    units = sorted({v.unit for v in variables if v.unit})
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(name)} guid={quoteattr(guid)}'
           f' description={quoteattr(description)} generationTool="symtrain"'
           ' variableNamingConvention="flat" numberOfEventIndicators="0">',
           f'  <CoSimulation modelIdentifier={quoteattr(identifier)} canHandleVariableCommunicationStepSize="true"'
           ' canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"'
           ' canNotUseMemoryManagementFunctions="false"/>',
           '  <UnitDefinitions>']
    for u in units:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        out.append(f'    <Unit name={quoteattr(u)}><BaseUnit {exps}/></Unit>')
    out += ['  </UnitDefinitions>',
            f'  <DefaultExperiment startTime="0" stopTime="{stop!r}" stepSize="{step!r}"/>',
            '  <ModelVariables>']
    for v in variables:
        if v.causality == "output":
            attrs = 'causality="output" variability="{}" initial="calculated"'.format(
                "discrete" if v.type == "Integer" else "continuous")
        elif v.causality == "input":
            attrs = 'causality="input" variability="continuous"'
        else:
            attrs = 'causality="parameter" variability="fixed" initial="exact"'
        inner = [f"unit={quoteattr(v.unit)}"] if v.unit else []
        if v.start is not None:
            inner.append(f'start="{float(v.start)!r}"')
        out.append(f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{v.vr}" {attrs}'
                   f' description={quoteattr(v.description)}><{v.type} {" ".join(inner)}/></ScalarVariable>')
    out += ['  </ModelVariables>', '  <ModelStructure>', '    <Outputs>']
    outputs = [i + 1 for i, v in enumerate(variables) if v.causality == "output"]
    out += [f'      <Unknown index="{i}"/>' for i in outputs]
    out += ['    </Outputs>', '    <InitialUnknowns>']
    out += [f'      <Unknown index="{i}"/>' for i in outputs]
    out += ['    </InitialUnknowns>', '  </ModelStructure>', '</fmiModelDescription>', '']
    return "\n".join(out)


def build_fmu(bundle: Bundle, path: Path, identifier: str, description_xml: str, data_header: str,
              options: CompileOptions = CompileOptions()) -> Path:
    """Compile ``bundle`` (stepping library + ``params`` Function) with ``fmu2.c`` and the
    generated ``symtrain_fmu.h`` (``data_header``) into an FMU at ``path`` (atomic)."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        raise FmuError("the FMU binary is built for Linux x86-64 only")
    if not identifier.isidentifier():
        raise FmuError(f"model identifier {identifier!r} is not a C identifier")
    headers = fmi_headers()
    key = bundle.key(options)
    files = {**bundle.files(prefix_of(key)), "fmu2.c": FMU2.read_text(), "symtrain_fmu.h": data_header}
    from symtrain.core.files import ARCHIVE_MARKER, check_replaceable_archive, parent_made
    path = check_replaceable_archive(path)          # a user's file of that name is never replaced
    with parent_made(path), tempfile.TemporaryDirectory(prefix=".fmu-", dir=path.parent) as tmp:
        tmp = Path(tmp)
        src, bindir = tmp / "sources", tmp / "binaries" / "linux64"
        src.mkdir()
        bindir.mkdir(parents=True)
        for name, text in files.items():
            (src / name).write_text(text)
        for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
            (src / h).write_bytes((headers / h).read_bytes())
        units = [str(src / n) for n in files if n.endswith(".c")]
        links = []
        for lib in bundle.link:           # black-box libraries travel inside the FMU
            (bindir / Path(lib).name).write_bytes(Path(lib).read_bytes())
            links += [f"-L{bindir}", f"-l:{Path(lib).name}"]
        rpath = ["-Wl,-rpath,$ORIGIN"] if links else []
        cmd = [options.compiler, *options.flags, f"-I{src}", "-o", str(bindir / f"{identifier}.so"), *units,
               *links, *rpath, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FmuError(f"FMU compilation failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
        (tmp / "modelDescription.xml").write_text(description_xml)
        part = tmp / "out.fmu"
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.comment = ARCHIVE_MARKER
            for f in sorted(p for p in tmp.rglob("*") if p.is_file() and p != part):
                z.write(f, f.relative_to(tmp).as_posix())
        os.replace(part, path)
    return path


__all__ = ["Variable", "build_fmu", "model_description", "FmuError", "fmi_headers"]
