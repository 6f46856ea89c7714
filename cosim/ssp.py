"""SSP archives (System Structure and Parameterization 1.0, Modelica Association): a system structure
of FMUs written as an ``.ssp`` for other co-simulation engines, and an ``.ssp`` read back as scenario
data (the dict a scenario TOML parses to).

An archive holds ``SystemStructure.ssd`` (one ``ssd:System``: an ``ssd:Component`` per FMU with its
inputs and outputs as connectors, the connections, the units, a ``ssd:DefaultExperiment`` with the
start and stop time), the FMUs under ``resources/`` and one parameter set ``resources/<component>.ssv``
per component that has start values (parameters and unconnected inputs), bound to that component by
an ``ssd:ParameterBinding``. SSP has no macro step or master algorithm: they go into an annotation of
type ``org.cosim.simulation`` on the default experiment, and the step also into OSP's
``com.opensimulationplatform`` annotation, which libcosim reads. Python blocks, the reference profile
and events have no SSP form: exporting a scenario with them is refused.
The prefixes ``ssd``, ``ssc``, ``ssv``, ``osp`` are the standard's: libcosim and Ecos match them literally.
"""

from __future__ import annotations

import hashlib
import os
import posixpath
import re
import shutil
import zipfile
from pathlib import Path

from .checks import Checker, ScenarioError, nearest
from .scratch import publish_folder
from .units import BASE_UNIT_FIELDS

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "urn:cosim:ssp:annotations",  # the namespace of our own annotations' elements
}
SSD_FILE = "SystemStructure.ssd"
SIMULATION_ANNOTATION = "org.cosim.simulation"
COMPONENT_ANNOTATION = "org.cosim.component"
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"
CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String")  # libcosim refuses a connector of another type
CACHE_ENV = "COSIM_SSP_CACHE"


def _q(prefix: str, name: str) -> str:
    return f"{{{NS[prefix]}}}{name}"


def _ssp_type(type_name: str) -> str | None:
    """The SSP 1.0 type of a model's variable type (FMI 2.0 or 3.0 names), or None."""
    if type_name in ("Real", "Float64", "Float32"):
        return "Real"
    if type_name == "Integer" or re.fullmatch(r"U?Int(8|16|32|64)", type_name):
        return "Integer"
    return type_name if type_name in ("Boolean", "String", "Enumeration", "Binary") else None


# ---- export ----------------------------------------------------------------------------------------


def export_ssp(structure, path: str | Path) -> Path:
    """Write `structure` (a SystemStructure of FMUs) as an SSP archive at `path`; ScenarioError for
    what SSP cannot express (blocks, the reference profile, events, connections with no connector)."""
    _refuse_inexpressible(structure)
    from lxml import etree

    path = Path(path)
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv")},
                         version="1.0", name=structure.name, generationTool="cosim")
    if structure.title != structure.name:
        root.set("description", structure.title)
    system = etree.SubElement(root, _q("ssd", "System"), name=structure.name)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    resources = _resource_names(structure)
    parameter_files: dict[str, str] = {}
    units: dict[str, object] = {}
    for comp in structure.components.values():
        source = resources[str(comp.model.path)]
        element = etree.SubElement(elements, _q("ssd", "Component"), name=comp.name, type=FMU_TYPE, source=source)
        _write_connectors(element, comp, units)
        if comp.start_values:
            ssv = _unique(f"resources/{_file_name(comp.name)}.ssv", parameter_files.values())
            parameter_files[comp.name] = ssv
            bindings = etree.SubElement(element, _q("ssd", "ParameterBindings"))
            etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=ssv)
        if comp.step_multiple > 1:  # multi-rate: ours, and libcosim's step-size hint
            annotations = etree.SubElement(element, _q("ssd", "Annotations"))
            ours = _annotation(annotations, COMPONENT_ANNOTATION, "cosim")
            etree.SubElement(ours, _q("cosim", "Component"), step_multiple=str(comp.step_multiple))
            osp = _annotation(annotations, OSP_ANNOTATION, "osp")
            etree.SubElement(osp, _q("osp", "StepSizeHint"), value=repr(comp.step_multiple * structure.settings.step))
    connections = etree.SubElement(system, _q("ssd", "Connections")) if structure.connections else None
    for conn in structure.connections:
        etree.SubElement(connections, _q("ssd", "Connection"), startElement=conn.source,
                         startConnector=conn.source_var, endElement=conn.target, endConnector=conn.target_var)
    if units:
        _write_units(root, units)
    _write_experiment(root, structure)
    partial = path.with_name(f".{path.name}.partial")  # renamed into place: never half an archive at `path`
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_FILE, etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True))
            for fmu, name in resources.items():
                archive.write(fmu, name)
            for comp_name, name in parameter_files.items():
                archive.writestr(name, _parameter_set(structure.name, structure.components[comp_name]))
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


def _refuse_inexpressible(structure) -> None:
    blocks = [c for c in structure.components.values() if c.kind != "fmu"]
    problems = []
    if blocks:
        problems.append("Python blocks are not FMUs: " + ", ".join(
            f"{c.name} ({'the [reference] profile' if c.profile is not None else 'block ' + repr(c.model.name)})"
            for c in blocks))
    if structure.events:
        problems.append(f"events are not SSP elements: the scenario has {len(structure.events)}")
    unwritable = [str(c) for c in structure.connections if not blocks and not (
        _connector(structure.variable(f"{c.source}.{c.source_var}")) and
        _connector(structure.variable(f"{c.target}.{c.target_var}")))]
    if unwritable:
        problems.append(f"connections of variables with no SSP connector ({', '.join(CONNECTOR_TYPES)} scalars "
                        f"have one): {', '.join(unwritable)}")
    if problems:
        key = "events[0]" if structure.events and not blocks else "connections" if not blocks else \
            "reference" if blocks[0].profile is not None else f"components.{blocks[0].name}"
        raise structure.scenario.checker().error(
            key, "cannot be expressed in SSP, which describes FMUs, their connections and start values only: "
            + "; ".join(problems) + ". Export the FMUs alone and reference the .ssp from a scenario (ssp = "
            "\"FILE.ssp\") that adds the blocks and events")


def _resource_names(structure) -> dict[str, str]:
    """FMU file -> its name in the archive (resources/<file name>; one entry per file, however many
    components share it; a different file of the same name gets a numbered one)."""
    names: dict[str, str] = {}
    for comp in structure.components.values():
        fmu = str(comp.model.path)
        if fmu not in names:
            names[fmu] = _unique(f"resources/{Path(fmu).name}", names.values())
    return names


def _unique(name: str, taken) -> str:
    stem, dot, ext = name.rpartition(".")
    candidate, k = name, 1
    while candidate in set(taken):
        k += 1
        candidate = f"{stem}_{k}{dot}{ext}"
    return candidate


def _file_name(name: str) -> str:
    return re.sub(r"[^\w.-]", "_", name) or "component"


def _connector(var) -> bool:
    """A variable written as an SSP connector: a scalar of a type libcosim reads (Real, Integer, ...)."""
    return _ssp_type(var.type) in CONNECTOR_TYPES and var.array is None


def _write_connectors(element, comp, units: dict) -> None:
    from lxml import etree

    variables = [v for v in comp.variables.values() if v.causality in ("input", "output") and _connector(v)]
    if not variables:
        return
    unit_definitions = {u.name: u for u in (getattr(comp.model.fmi, "unitDefinitions", None) or [])}
    connectors = etree.SubElement(element, _q("ssd", "Connectors"))
    for var in variables:
        connector = etree.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=var.causality)
        kind = etree.SubElement(connector, _q("ssc", _ssp_type(var.type)))
        if _ssp_type(var.type) == "Real" and var.unit:  # "": no unit declared
            definition = _base_unit(var.unit, unit_definitions)
            if definition is not None:
                kind.set("unit", var.unit)
                units.setdefault(var.unit, definition)


def _base_unit(unit: str, definitions: dict):
    """(exponents, factor, offset) of `unit`: the FMU's own definition, else cosim.units' table."""
    from .units import UNITS

    if unit in definitions and definitions[unit].baseUnit is not None:
        base = definitions[unit].baseUnit
        return tuple(int(getattr(base, f, 0) or 0) for f in BASE_UNIT_FIELDS), float(base.factor), float(base.offset)
    if unit in UNITS:
        exponents, factor = UNITS[unit]
        return tuple(exponents), float(factor), 0.0
    return None


def _write_units(root, units: dict) -> None:
    from lxml import etree

    element = etree.SubElement(root, _q("ssd", "Units"))
    for name, (exponents, factor, offset) in sorted(units.items()):
        unit = etree.SubElement(element, _q("ssc", "Unit"), name=name)
        base = etree.SubElement(unit, _q("ssc", "BaseUnit"))
        for field, exponent in zip(BASE_UNIT_FIELDS, exponents):
            if exponent:
                base.set(field, str(exponent))
        if factor != 1.0:
            base.set("factor", repr(factor))
        if offset != 0.0:
            base.set("offset", repr(offset))


def _write_experiment(root, structure) -> None:
    from lxml import etree

    s = structure.settings
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(s.start), stopTime=repr(s.stop))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    ours = _annotation(annotations, SIMULATION_ANNOTATION, "cosim")
    simulation = etree.SubElement(ours, _q("cosim", "Simulation"), step=repr(s.step), algorithm=s.algorithm,
                                  extrapolation=str(s.extrapolation), feedthrough=s.feedthrough)
    order = structure.scenario.data.get("simulation", {}).get("order")
    if order is not None:  # only an order the scenario gave; a derived one is derived again on reading
        simulation.set("order", " ".join(order))
    osp = _annotation(annotations, OSP_ANNOTATION, "osp")
    algorithm = etree.SubElement(osp, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(s.step))


def _annotation(parent, kind: str, prefix: str):
    """An ssc:Annotation declaring its content's namespace on itself: libcosim takes every child of
    osp:Algorithm, an xmlns attribute too, for an algorithm."""
    from lxml import etree

    return etree.SubElement(parent, _q("ssc", "Annotation"), nsmap={prefix: NS[prefix]}, type=kind)


def _parameter_set(name: str, comp) -> bytes:
    """The component's start values as an ssv:ParameterSet of bare variable names (as libcosim and
    Ecos apply a component's binding). Every set has the scenario's name: Ecos applies the sets of
    one name together."""
    from lxml import etree

    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]}, version="1.0", name=name)
    parameters = etree.SubElement(root, _q("ssv", "Parameters"))
    for var, value in comp.start_values.items():
        spec = comp.variables[var]
        kind = _ssp_type(spec.type)
        names = {number: name for name, number in getattr(spec, "items", ())}  # an enumeration's items
        if kind == "Real":
            text = repr(float(value))
        elif kind == "Boolean":
            text = "true" if value else "false"
        elif kind == "Enumeration" and value in names:  # SSP gives an enumeration's value by its item's name
            text = names[value]
        elif kind in ("Integer", "Enumeration"):
            kind, text = "Integer", str(int(value))
        else:  # String; Binary as hexadecimal digits
            text = str(value)
        parameter = etree.SubElement(parameters, _q("ssv", "Parameter"), name=var)
        etree.SubElement(parameter, _q("ssv", kind), value=text)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


# ---- reading ---------------------------------------------------------------------------------------


def read_ssp(path: str | Path) -> dict:
    """The scenario data of an SSP archive (`components` with `fmu` paths into the archive's cache
    folder and `parameters`, `connections`, `simulation`, `title`); ScenarioError names the file
    and element of an archive cosim cannot read."""
    return _Reader(Path(path)).data()


def ssp_document(path: str | Path) -> tuple[dict, str, Path]:
    """(data, text, path) of an SSP archive as a scenario document: the text is the SSD with the
    archive's hash in front (the scenario's hash covers the FMUs and parameter sets too)."""
    reader = _Reader(Path(path))
    data = reader.data()
    if "step" not in data.get("simulation", {}):
        raise ScenarioError(path, "ssd:DefaultExperiment", f"no macro step: the archive has no '{SIMULATION_ANNOTATION}' "
                            f"or '{OSP_ANNOTATION}' annotation with one; reference it from a scenario (ssp = "
                            f"\"{Path(path).name}\") that gives [simulation] step")
    return data, f"<!-- {Path(path).name} sha256 {reader.digest} -->\n{reader.ssd_text}", Path(path)


class _Reader:
    def __init__(self, path: Path):
        self.path = path
        if not path.is_file():
            raise ScenarioError(path, "", "SSP file not found")
        if not zipfile.is_zipfile(path):
            raise ScenarioError(path, "", "not an SSP archive: not a zip file")
        self.digest = hashlib.sha256(path.read_bytes()).hexdigest()
        with zipfile.ZipFile(path) as archive:
            self.members = set(archive.namelist())
            if SSD_FILE not in self.members:
                raise ScenarioError(path, "", f"not an SSP archive: no {SSD_FILE} at its root (it holds "
                                    f"{sorted(self.members)[:8]})")
            self.ssd_text = archive.read(SSD_FILE).decode("utf-8", "replace")
            self.root = self.xml(archive, SSD_FILE)
            self._archive = archive
            self.components: dict[str, dict] = {}
            self.sources: dict[str, str] = {}  # component -> its FMU's name in the archive
            self.connectors: dict[str, set[str]] = {}  # component -> its connectors' names
            self._read()
        del self._archive

    def error(self, where: str, message: str) -> ScenarioError:
        return ScenarioError(self.path, where, message)

    def xml(self, archive, member: str):
        from lxml import etree

        try:
            return etree.fromstring(archive.read(member))
        except etree.XMLSyntaxError as exc:
            raise self.error(member, f"not valid XML: {exc}") from None

    def _read(self) -> None:
        root = self.root
        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise self.error(SSD_FILE, f"the root element is {root.tag}, not ssd:SystemStructureDescription of "
                             "SSP 1.0 (namespace " + NS["ssd"] + ")")
        system = root.find("ssd:System", NS)
        if system is None:
            raise self.error(SSD_FILE, "no ssd:System element")
        where = f"ssd:System '{system.get('name')}'"
        if system.find("ssd:SignalDictionaries", NS) is not None:
            raise self.error(f"{where}/ssd:SignalDictionaries", "signal dictionaries are not supported: cosim reads "
                             "direct connections between components")
        for element in system.findall("ssd:Elements/*", NS):
            if element.tag == _q("ssd", "Component"):
                self.component(element)
            elif element.tag == _q("ssd", "System"):
                raise self.error(f"{where}/ssd:Elements/ssd:System '{element.get('name')}'", "nested systems are not "
                                 "supported: cosim reads one flat system of FMU components")
            elif element.tag == _q("ssd", "SignalDictionaryReference"):
                raise self.error(f"{where}/ssd:Elements/ssd:SignalDictionaryReference '{element.get('name')}'",
                                 "signal dictionaries are not supported")
        if not self.components:
            raise self.error(f"{where}/ssd:Elements", "no ssd:Component: the system has nothing to simulate")
        self.bindings(system, None, where)  # system-level bindings name 'component.variable'
        self.connections = [self.connection(k, c) for k, c in
                            enumerate(system.findall("ssd:Connections/ssd:Connection", NS))]
        self.simulation = self.experiment(root.find("ssd:DefaultExperiment", NS))

    def component(self, element) -> None:
        name = element.get("name")
        where = f"ssd:Component '{name}'"
        if not name or "." in name or "->" in name or name != name.strip():
            raise self.error(where, "a component name must be non-empty, without '.', '->' or surrounding spaces "
                             "(cosim names variables 'component.variable')")
        if name in self.components:
            raise self.error(where, "two components have this name")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise self.error(where, f"type {kind!r} is not supported: only FMUs ({FMU_TYPE})")
        if element.get("implementation", "any") not in ("any", "CoSimulation"):
            raise self.error(where, f"implementation {element.get('implementation')!r}: cosim runs FMI "
                             "Co-Simulation FMUs")
        source = element.get("source")
        if not source:
            raise self.error(where, "no 'source' attribute (the FMU, e.g. resources/Model.fmu)")
        member = self.member(source, where)
        self.sources[name] = member
        self.connectors[name] = {c.get("name") for c in element.findall("ssd:Connectors/ssd:Connector", NS)}
        self.components[name] = {"fmu": member, "parameters": {}}
        self.bindings(element, name, where)
        for note in element.findall("ssd:Annotations/ssc:Annotation", NS):
            if note.get("type") == COMPONENT_ANNOTATION:
                ours = note.find("cosim:Component", NS)
                if ours is not None and ours.get("step_multiple"):
                    self.components[name]["step_multiple"] = self.converted(ours.get("step_multiple"), int,
                                                                         f"{where}: step_multiple")

    def member(self, source: str, where: str) -> str:
        """A relative URI of the archive, as its member name."""
        if re.match(r"^[A-Za-z][A-Za-z0-9+.-]*:", source):
            raise self.error(where, f"source {source!r}: only files inside the archive (relative URIs) are supported")
        name = posixpath.normpath(source.replace("\\", "/")).lstrip("/")
        if name.startswith("..") or name not in self.members:
            raise self.error(where, f"source {source!r} is not a file of the archive")
        return name

    def bindings(self, element, component: str | None, where: str) -> None:
        """Apply the element's parameter bindings in order (a later one overrides an earlier)."""
        for k, binding in enumerate(element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)):
            here = f"{where}/ssd:ParameterBinding[{k}]"
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise self.error(here, "parameter mappings (ssd:ParameterMapping, .ssm) are not supported")
            if binding.get("type", "application/x-ssp-parameter-set") != "application/x-ssp-parameter-set":
                raise self.error(here, f"type {binding.get('type')!r} is not supported: only SSP parameter sets (.ssv)")
            source = binding.get("source")
            if source is not None:
                if binding.get("sourceBase", "SSD") != "SSD":
                    raise self.error(here, "a parameter source inside the component (sourceBase='component') is "
                                     "not supported")
                member = self.member(source, here)
                here = f"{member} (bound in {here})"
                parameter_set = self.xml(self._archive, member)
            else:
                parameter_set = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if parameter_set is None:
                    raise self.error(here, "neither a 'source' nor inline ssd:ParameterValues")
            if parameter_set.tag != _q("ssv", "ParameterSet"):
                raise self.error(here, f"the root element is {parameter_set.tag}, not ssv:ParameterSet")
            prefix = binding.get("prefix", "")
            for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
                self.parameter(parameter, prefix, component, here)

    def parameter(self, parameter, prefix: str, component: str | None, where: str) -> None:
        name = prefix + (parameter.get("name") or "")
        here = f"{where}: parameter '{name}'"
        value = None
        for kind, convert in (("Real", float), ("Integer", int), ("Boolean", _boolean), ("String", str),
                              ("Enumeration", str), ("Binary", str)):  # an enumeration by its item's name
            typed = parameter.find(f"ssv:{kind}", NS)
            if typed is not None:
                value = self.converted(typed.get("value"), convert, here)
                break
        if value is None:
            raise self.error(here, "no value: expected one of ssv:Real, Integer, Boolean, String, Enumeration, Binary")
        if component is None:  # a system-level binding: 'component.variable'
            component, _, name = name.partition(".")
            if component not in self.components:
                raise self.error(here, f"the system has no component '{component}'{nearest(component, self.components)}"
                                 f"; a system's parameter is named 'component.variable'")
        self.components[component]["parameters"][name] = value

    def converted(self, text, convert, where: str):
        try:
            return convert(text)
        except (TypeError, ValueError):
            raise self.error(where, f"{text!r} is not a valid {convert.__name__} value") from None

    def connection(self, k: int, element) -> str:
        get = element.get
        where = f"ssd:Connection[{k}] ({get('startElement')}.{get('startConnector')} -> {get('endElement')}." \
                f"{get('endConnector')})"
        ends = []
        for end in ("start", "end"):
            name, connector = get(f"{end}Element"), get(f"{end}Connector")
            if name is None:
                raise self.error(where, f"no {end}Element: connections to the system's own connectors are not supported")
            if name not in self.components:
                raise self.error(where, f"{end}Element '{name}' is not a component of the system"
                                 f"{nearest(name, self.components)}; the components are {sorted(self.components)}")
            if connector not in self.connectors[name]:
                raise self.error(where, f"{end}Connector '{connector}' is not a connector of component '{name}'"
                                 f"{nearest(str(connector), self.connectors[name])}")
            ends.append(f"{name}.{connector}")
        for child in element:
            if isinstance(child.tag, str) and child.tag.endswith("Transformation"):  # not a comment
                raise self.error(where, f"{child.tag.split('}')[-1]} on a connection is not supported: cosim "
                                 "connects an output to an input unchanged")
        return f"{ends[0]} -> {ends[1]}"

    def experiment(self, element) -> dict:
        simulation: dict = {}
        if element is None:
            return simulation
        where = "ssd:DefaultExperiment"
        for attribute, key in (("startTime", "start"), ("stopTime", "stop")):
            if element.get(attribute) is not None:
                simulation[key] = self.converted(element.get(attribute), float, f"{where} {attribute}")
        for note in element.findall("ssd:Annotations/ssc:Annotation", NS):
            ours = note.find("cosim:Simulation", NS) if note.get("type") == SIMULATION_ANNOTATION else None
            if ours is not None:
                for key, convert in (("step", float), ("algorithm", str), ("extrapolation", int), ("order", str.split),
                                     ("feedthrough", str)):
                    if ours.get(key) is not None:
                        simulation[key] = self.converted(ours.get(key), convert, f"{where} {SIMULATION_ANNOTATION} {key}")
            elif note.get("type") == OSP_ANNOTATION and "step" not in simulation:  # an OSP archive's step
                fixed = note.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
                if fixed is not None and fixed.get("baseStepSize") is not None:
                    simulation["step"] = self.converted(fixed.get("baseStepSize"), float, f"{where} baseStepSize")
        return simulation

    def data(self) -> dict:
        folder = self.extract()
        components = {}
        for name, table in self.components.items():
            components[name] = {**table, "fmu": str(folder / self.sources[name])}
            if not table["parameters"]:
                del components[name]["parameters"]
        root = self.root
        data = {"title": root.get("description") or root.get("name") or self.path.stem, "components": components,
                "connections": self.connections}
        if self.simulation:
            data["simulation"] = dict(self.simulation)
        return data

    def extract(self) -> Path:
        """The archive's FMUs in the cache folder of its hash, extracted once (atomically: a folder is
        renamed into place, so that parallel readers never see half an FMU)."""
        folder = cache_dir() / self.digest[:16]
        wanted = sorted(set(self.sources.values()))
        if all((folder / name).is_file() for name in wanted):
            return folder

        def fill(staging: Path) -> None:
            with zipfile.ZipFile(self.path) as archive:
                for name in wanted:
                    (staging / name).parent.mkdir(parents=True, exist_ok=True)
                    with archive.open(name) as src, open(staging / name, "wb") as dst:
                        shutil.copyfileobj(src, dst)

        if folder.exists():  # an incomplete folder of an older cosim or a crash: replaced
            shutil.rmtree(folder, ignore_errors=True)
        publish_folder(folder, fill)
        return folder


def _boolean(text) -> bool:
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ValueError(text)


_boolean.__name__ = "Boolean"  # the type an error message names ("... is not a valid Boolean value")


def cache_dir() -> Path:
    """Where the FMUs of read archives are kept: $COSIM_SSP_CACHE, else the user's cache folder."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cosim" / "ssp"


# ---- a scenario that references an archive -----------------------------------------------------------


def merge_referenced(data: dict, path: Path | None, text: str) -> tuple[dict, str]:
    """A scenario document with `ssp = "FILE.ssp"`: the archive's components, connections, start values
    and simulation settings under the scenario's own tables, which add to them or override them (a
    component's table key by key, its parameters one by one; a connection into an input replaces the
    archive's connection into it, or its start value). The text gets the archive's hash appended as a
    comment, so that the scenario's hash follows the archive."""
    check = Checker(path, text)
    reference = data["ssp"]
    if not isinstance(reference, str) or not reference.endswith(".ssp"):
        raise check.error("ssp", f"expected the path of an .ssp archive, got {reference!r}")
    ssp_path = Path(reference)
    if not ssp_path.is_absolute():
        ssp_path = (path.parent if path else Path.cwd()) / ssp_path
    if not ssp_path.is_file():
        raise check.error("ssp", f"SSP file {ssp_path} does not exist")
    reader = _Reader(ssp_path)
    base = reader.data()
    merged = {**base, **{k: v for k, v in data.items() if k not in ("components", "connections", "simulation")}}
    own_simulation = data.get("simulation", {})  # not a table: left for the structure's message
    merged["simulation"] = {**base.get("simulation", {}), **own_simulation} if isinstance(own_simulation, dict) \
        else own_simulation
    components = {name: dict(table, parameters=dict(table.get("parameters", {})))
                  for name, table in base["components"].items()}
    own_components = data.get("components") or {}
    for name, table in (own_components.items() if isinstance(own_components, dict) else []):
        if name in components and isinstance(table, dict):
            own = components[name]
            if "fmu" in table or "block" in table:  # the model is replaced: the archive's goes
                own.pop("fmu", None)
            own.update({k: v for k, v in table.items() if k != "parameters"})
            if isinstance(table.get("parameters"), dict):
                own["parameters"].update(table["parameters"])
            elif "parameters" in table:  # not a table: left for the structure's message
                own["parameters"] = table["parameters"]
        else:
            components[name] = table
    own_connections = data.get("connections", [])
    if not isinstance(own_connections, list):  # left for the structure's message
        merged["components"], merged["connections"] = components, own_connections
        return merged, text
    driven = {_target(connection) for connection in own_connections} - {None}
    if isinstance(data.get("reference"), dict):
        driven.add(str(data["reference"].get("target", "")).strip())
    for target in driven:  # connected now: the archive's start value of that input goes
        name, _, var = target.partition(".")
        if isinstance(components.get(name), dict) and isinstance(components[name].get("parameters"), dict):
            components[name]["parameters"].pop(var, None)
    for table in components.values():
        if isinstance(table, dict) and table.get("parameters") == {}:
            del table["parameters"]
    merged["components"] = components
    kept = [c for c in base["connections"] if _target(c) not in driven]
    merged["connections"] = kept + list(own_connections)
    return merged, f"{text}\n# {ssp_path.name} sha256 {reader.digest}\n"


def _target(connection) -> str | None:
    return connection.split("->", 1)[1].strip() if isinstance(connection, str) and "->" in connection else None
