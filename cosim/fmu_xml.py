"""The ``modelDescription.xml`` of a model table (:class:`cosim.fmu_build.ModelTable`): FMI 2.0, or
FMI 3.0 with the FMU's ``sources/buildDescription.xml``.

Generated from the same variable table as the FMU's C sources (:mod:`cosim.fmu_build`), so the
description an importer reads and the code it runs cannot disagree. Value references are the rows of
the table, in order; FMI 3.0's independent variable ``time`` takes the first one after them
(``FW_VR_TIME`` of the framework).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from .fmu_table import FLOAT_TYPES, INT_RANGES
from .units import BASE_UNIT_FIELDS, UNITS

LOG_CATEGORIES = [
    ("logDebug", "debug messages (when logging is on)"),
    ("logWarning", "warnings"),
    ("logDiscard", "discarded calls"),
    ("logError", "errors: the variable, its value and what was expected"),
    ("logFatal", "fatal errors"),
]


def _fmt(value: float) -> str:
    return repr(float(value))


def start_text(v) -> str:
    """A variable's start value as the XML writes it."""
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type in ("Integer", "Enumeration"):
        return str(int(v.start))
    if v.type == "String":
        return str(v.start)
    return _fmt(v.start)


def _unit_definitions(table, extra: tuple[str, ...] = ()) -> list[str]:
    units = sorted({v.unit for v in table.variables if v.type in FLOAT_TYPES and v.unit} | set(extra))
    if not units:  # the schema wants at least one Unit in a UnitDefinitions element
        return []
    out = ["  <UnitDefinitions>"]
    for unit in units:
        exps, factor = UNITS[unit]
        attrs = " ".join(f'{n}="{e}"' for n, e in zip(BASE_UNIT_FIELDS, exps) if e)
        factor_attr = f' factor="{_fmt(factor)}"' if factor != 1.0 else ""
        out.append(f'    <Unit name="{unit}"><BaseUnit {attrs}{factor_attr}/></Unit>')
    out.append("  </UnitDefinitions>")
    return out


def _type_definitions(table) -> list[str]:
    if not table.enumerations:
        return []
    out = ["  <TypeDefinitions>"]
    for name, items in table.enumerations.items():
        out.append(f"    <SimpleType name={quoteattr(name)}>")
        out.append("      <Enumeration>")
        out += [f'        <Item name={quoteattr(item)} value="{k}"/>' for k, item in enumerate(items, start=1)]
        out.append("      </Enumeration>")
        out.append("    </SimpleType>")
    out.append("  </TypeDefinitions>")
    return out


def _scalar_variable(k: int, v) -> list[str]:
    initial = f' initial="{v.initial_attr}"' if v.initial_attr else ""
    head = (f'    <ScalarVariable name="{v.name}" valueReference="{k}" description={quoteattr(v.description)}'
            f' causality="{v.causality}" variability="{v.variability}"{initial}>')
    attrs = []
    if v.type == "Enumeration":
        attrs.append(f"declaredType={quoteattr(v.declared_type)}")
    if v.type == "Real" and v.unit:  # a unitless Real has no unit attribute
        attrs.append(f'unit="{v.unit}"')
    if v.has_start:
        attrs.append(f"start={quoteattr(start_text(v))}")
    if v.type in ("Real", "Integer"):
        lo = 1 if v.positive and v.min is None else v.min  # a positive Integer (a Real has its min > 0)
        if lo is not None:
            attrs.append(f'min="{int(lo) if v.type == "Integer" else _fmt(lo)}"')
        if v.max is not None:
            attrs.append(f'max="{int(v.max) if v.type == "Integer" else _fmt(v.max)}"')
    if v.type == "Real" and v.state:
        attrs.append(f'nominal="{_fmt(v.nominal)}"')
    return [head, "      " + " ".join([f"<{v.type}", *attrs]) + "/>", "    </ScalarVariable>"]


def _model_structure(table) -> list[str]:
    out = ["  <ModelStructure>", "    <Outputs>"]
    for k, v in enumerate(table.variables):
        if v.causality == "output":
            # dependencies="" (none) rather than no attribute, which would mean "on every input"
            deps = " ".join(str(table.index(d) + 1) for d in v.depends)
            kinds = " ".join("dependent" for _ in v.depends)
            out.append(f'      <Unknown index="{k + 1}" dependencies="{deps}" dependenciesKind="{kinds}"/>')
    out += ["    </Outputs>", "    <InitialUnknowns>"]
    for k, v in enumerate(table.variables):
        if v.causality in ("output", "calculatedParameter"):
            out.append(f'      <Unknown index="{k + 1}"/>')
    out += ["    </InitialUnknowns>", "  </ModelStructure>"]
    return out


def generate_model_description(table, token: str, source_files: list[str]) -> str:
    """The model description of ``table`` with instantiation token (GUID) ``token``, listing the C
    ``source_files`` the FMU carries (fmpy builds a source FMU from that list)."""
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f'  modelName="{table.identifier}"',
        f'  guid="{token}"',
        f"  description={quoteattr(table.description)}",
        '  generationTool="cosim.fmu_build (models_src framework)"',
        '  variableNamingConvention="structured"',
        '  numberOfEventIndicators="0">',
        f'  <CoSimulation modelIdentifier="{table.identifier}" canHandleVariableCommunicationStepSize="true"'
        ' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true"'
        ' providesDirectionalDerivative="false">',
        "    <SourceFiles>",
        *[f'      <File name="{name}"/>' for name in source_files],
        "    </SourceFiles>",
        "  </CoSimulation>",
        *_unit_definitions(table),
        *_type_definitions(table),
        "  <LogCategories>",
        *[f'    <Category name="{name}" description="{text}"/>' for name, text in LOG_CATEGORIES],
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{_fmt(table.default_step)}"/>',
        "  <ModelVariables>",
    ]
    for k, v in enumerate(table.variables):
        out += _scalar_variable(k, v)
    out += ["  </ModelVariables>", *_model_structure(table), "</fmiModelDescription>", ""]
    return "\n".join(out)


# ---- FMI 3.0 ----------------------------------------------------------------------------------------

TIME_DESCRIPTION = "simulation time"

# What the FMI 3.0 layer (models_src/framework/fmi3_api.c) does: variable communication steps, FMU
# state get/set/serialization; no event mode (eventModeUsed = true is refused), no intermediate
# update, no derivatives; it may return early from fmi3DoStep (when the model ends the simulation
# within a step and the importer allowed early return).
FMI3_CAPABILITIES = {
    "canHandleVariableCommunicationStepSize": "true",
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "false",
    "providesAdjointDerivatives": "false",
    "providesPerElementDependencies": "false",
    "hasEventMode": "false",
    "providesIntermediateUpdate": "false",
    "mightReturnEarlyFromDoStep": "true",
    "canReturnEarlyAfterIntermediateUpdate": "false",
}


def _fmi3_text(vtype: str, value) -> str:
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype in FLOAT_TYPES:
        return _fmt(value)
    return str(int(value))


def _fmi3_start(v) -> str:
    """A variable's start value as FMI 3.0 writes it: an array's elements separated by spaces."""
    if v.type in ("String", "Binary"):
        return str(v.start or "")
    values = v.start if isinstance(v.start, list) else [v.start]
    return " ".join(_fmi3_text(v.type, x) for x in values)


def _fmi3_variable(k: int, v) -> list[str]:
    attrs = [f'name="{v.name}"', f'valueReference="{k}"', f"description={quoteattr(v.description)}",
             f'causality="{v.causality}"', f'variability="{v.variability}"']
    if v.initial_attr and v.causality != "input":
        attrs.append(f'initial="{v.initial_attr}"')
    if v.type == "Enumeration":
        attrs.append(f"declaredType={quoteattr(v.declared_type)}")
    if v.type in FLOAT_TYPES and v.unit:  # a unitless float has no unit attribute
        attrs.append(f'unit="{v.unit}"')
    if v.has_start and v.type not in ("String", "Binary"):
        attrs.append(f"start={quoteattr(_fmi3_start(v))}")
    if v.type in FLOAT_TYPES or v.type in INT_RANGES:
        lo = 1 if v.positive and v.min is None else v.min  # a positive integer (a float has its min > 0)
        for name, bound in (("min", lo), ("max", v.max)):
            if bound is not None:
                attrs.append(f'{name}="{_fmi3_text(v.type, bound)}"')
    if v.type == "Real" and v.state:
        attrs.append(f'nominal="{_fmt(v.nominal)}"')
    children = [f'      <Dimension start="{d}"/>' for d in v.dimensions or ()]
    if v.type in ("String", "Binary") and v.has_start:
        children.append(f"      <Start value={quoteattr(_fmi3_start(v))}/>")
    head = f"    <{v.fmi3_type} " + " ".join(attrs)
    return [head + "/>"] if not children else [head + ">", *children, f"    </{v.fmi3_type}>"]


def _fmi3_type_definitions(table) -> list[str]:
    if not table.enumerations:
        return []
    out = ["  <TypeDefinitions>"]
    for name, items in table.enumerations.items():
        out.append(f"    <EnumerationType name={quoteattr(name)}>")
        out += [f'      <Item name={quoteattr(item)} value="{k}"/>' for k, item in enumerate(items, start=1)]
        out.append("    </EnumerationType>")
    out.append("  </TypeDefinitions>")
    return out


def _fmi3_model_structure(table) -> list[str]:
    """Outputs with their dependencies (value references; "" for none: no attribute would mean every
    input), then the initial unknowns: outputs and calculated parameters."""
    out = ["  <ModelStructure>"]
    for k, v in enumerate(table.variables):
        if v.causality == "output":
            deps = " ".join(str(table.index(d)) for d in v.depends)
            kinds = " ".join("dependent" for _ in v.depends)
            out.append(f'    <Output valueReference="{k}" dependencies="{deps}" dependenciesKind="{kinds}"/>')
    for k, v in enumerate(table.variables):
        if v.causality in ("output", "calculatedParameter"):
            out.append(f'    <InitialUnknown valueReference="{k}"/>')
    out.append("  </ModelStructure>")
    return out


def generate_model_description_fmi3(table, token: str) -> str:
    """The FMI 3.0 model description of ``table`` with instantiation token ``token``; the sources are
    listed in :func:`generate_build_description`."""
    capabilities = " ".join(f'{name}="{value}"' for name, value in FMI3_CAPABILITIES.items())
    time_vr = len(table.variables)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="3.0"',
        f'  modelName="{table.identifier}"',
        f'  instantiationToken="{token}"',
        f"  description={quoteattr(table.description)}",
        '  generationTool="cosim.fmu_build (models_src framework)"',
        '  variableNamingConvention="structured">',
        f'  <CoSimulation modelIdentifier="{table.identifier}" {capabilities}/>',
        *_unit_definitions(table, extra=("s",)),
        *_fmi3_type_definitions(table),
        "  <LogCategories>",
        *[f'    <Category name="{name}" description="{text}"/>' for name, text in LOG_CATEGORIES],
        "  </LogCategories>",
        f'  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{_fmt(table.default_step)}"/>',
        "  <ModelVariables>",
        f'    <Float64 name="time" valueReference="{time_vr}" description="{TIME_DESCRIPTION}" '
        'causality="independent" variability="continuous" unit="s"/>',
    ]
    for k, v in enumerate(table.variables):
        out += _fmi3_variable(k, v)
    out += ["  </ModelVariables>", *_fmi3_model_structure(table), "</fmiModelDescription>", ""]
    return "\n".join(out)


def generate_build_description(table, source_files: list[str]) -> str:
    """The FMI 3.0 ``sources/buildDescription.xml``: the C99 sources fmpy (or any importer) compiles."""
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f'  <BuildConfiguration modelIdentifier="{table.identifier}">',
        '    <SourceFileSet language="C99">',
        *[f'      <SourceFile name="{name}"/>' for name in source_files],
        "    </SourceFileSet>",
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
        "",
    ])
